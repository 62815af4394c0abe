//! The verified path's rules (the module header of [`super`]): the target margin, the sampling
//! rounds' scores and raised targets, the plain-α fallback's test.

use super::*;

/// The verified path's rules ([`optimize_promp_with`], module header):
/// [`Algorithm1Options::robot_verified`]. Each is off at its zero value; both off give
/// [`optimize_promp_unverified`] followed by the verification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VerifiedTargets {
    /// The target margin m in standard errors of the verification: the passes optimise and
    /// accept every constraint at α + m with m = `margin_se` · √(α(1 − α)/n), n the
    /// verification's samples ([`VerifiedTargets::margin`]).
    pub margin_se: f64,
    /// Bound on the sampling rounds (0: none).
    pub sampling_rounds: usize,
    /// A tuning sample names a constraint when its p̂ < α − `flag_se` · SE.
    pub flag_se: f64,
    /// Plain-α fallback: when the margin run's last tuning sample still has a pair below
    /// α − k·SE (the verification's own test), the whole run is made once more at the plain α
    /// (m = 0, with its own sampling rounds) and the result whose tuning sample scores better
    /// ([`sampling_score`]) is kept. The margin changes the passes' path, and on Table 4 some
    /// paths ended where the moment-matched estimate of a repeller is grossly optimistic (a mean
    /// configuration inside an obstacle that the corner set does not see), which no raised
    /// target can mend; the repellers' mean guard
    /// ([`crate::constraints::Repellers::mean_guard`], off by default) rejects such a step in
    /// the estimate itself.
    pub plain_fallback: bool,
}

impl Default for VerifiedTargets {
    /// A margin of one standard error ([`DEFAULT_MARGIN_SE`]), at most
    /// [`DEFAULT_SAMPLING_ROUNDS`] rounds, constraints named at 1 SE below α, the plain-α
    /// fallback on.
    fn default() -> Self {
        Self {
            margin_se: DEFAULT_MARGIN_SE,
            sampling_rounds: DEFAULT_SAMPLING_ROUNDS,
            flag_se: 1.0,
            plain_fallback: true,
        }
    }
}

impl VerifiedTargets {
    /// Both rules off.
    pub fn off() -> Self {
        Self {
            margin_se: 0.0,
            sampling_rounds: 0,
            flag_se: 1.0,
            plain_fallback: false,
        }
    }

    /// m = `margin_se` · √(α(1 − α)/n) for a verification of `n_samples` samples (0 for none).
    pub fn margin(&self, alpha: f64, n_samples: usize) -> f64 {
        if n_samples == 0 || self.margin_se <= 0.0 {
            return 0.0;
        }
        self.margin_se * (alpha * (1.0 - alpha) / n_samples as f64).sqrt()
    }
}

/// Default of [`VerifiedTargets::margin_se`]. A constraint the passes accept at
/// F ≥ α + m − slack (slack 5·10⁻⁴, [`crate::optimize::passes::redetect_slack`]) with an exact moment
/// value fails the verification (p̂ < α − 3 SE) only on a draw ≈ 3.8 SE below its mean (10⁴
/// samples, α = 0.95: SE = 2.2·10⁻³), against ≈ 2.8 SE without the margin: the rate of such
/// draws falls from ≈ 3·10⁻³ to ≈ 10⁻⁴ per active constraint.
pub const DEFAULT_MARGIN_SE: f64 = 1.0;

/// Default of [`VerifiedTargets::sampling_rounds`]: a second round for a constraint whose
/// estimate is optimistic by more than the first raise took up.
pub const DEFAULT_SAMPLING_ROUNDS: usize = 2;

/// The largest target of a raised constraint: α + (1 − α)/2 (at α = 0.95, 0.975).
pub fn raised_target_cap(alpha: f64) -> f64 {
    alpha + 0.5 * (1.0 - alpha)
}

/// The tuning samples' seeds: the verification's seed XOR this (never the verification's own).
pub const TUNING_SEED_XOR: u64 = 0x7475_6e69_6e67_0001;

/// What the sampling rounds did ([`VerifiedTargets::sampling_rounds`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SamplingRounds {
    /// Rounds run (a round re-optimises the constraints a tuning sample named).
    pub rounds: usize,
    /// Rounds whose candidate was kept.
    pub kept: usize,
    /// Per round, the (step, constraint label) pairs the tuning sample named.
    pub named: Vec<Vec<(usize, String)>>,
    /// The tuning samples' seed.
    pub seed: u64,
    /// [`sampling_score`] of the last kept result's tuning sample (`None`: no tuning sample).
    pub score: Option<(usize, usize)>,
    /// Whether the plain-α run ([`VerifiedTargets::plain_fallback`]) was tried, and whether it
    /// was kept.
    pub fallback: (bool, bool),
    /// Wall-clock time of the verified path beyond the kept result's passes
    /// ([`RobotOptimization::time_s`], which includes the kept rounds' passes): the tuning
    /// samples, rejected candidates and a plain-α run not kept (s).
    pub time_s: f64,
}

/// How good a tuning sample is for the rounds' choice (smaller is better): the number of
/// (step, constraint) pairs below α − k·SE (the verification's own test), then of those below
/// α − `flag_se` · SE.
pub fn sampling_score(v: &Verification, flag_se: f64) -> (usize, usize) {
    let below = |k: f64| {
        v.steps
            .iter()
            .map(|s| {
                s.probability
                    .iter()
                    .zip(&s.standard_error)
                    .zip(&s.alpha)
                    .filter(|((p, se), a)| **p < **a - k * **se)
                    .count()
            })
            .sum::<usize>()
    };
    (below(v.se_factor), below(flag_se))
}

/// Whether a tuning score (`None`: no tuning sample) calls for the plain-α fallback
/// ([`VerifiedTargets::plain_fallback`]): some pair below the verification's own test.
pub fn needs_fallback(score: Option<(usize, usize)>) -> bool {
    score.is_some_and(|s| s.0 > 0)
}

/// Whether a candidate's tuning score is strictly better than the current one's (a candidate
/// without a tuning sample never is).
pub fn scores_better(candidate: Option<(usize, usize)>, current: Option<(usize, usize)>) -> bool {
    match (candidate, current) {
        (Some(c), Some(k)) => c < k,
        (Some(_), None) => true,
        (None, _) => false,
    }
}

/// The (step, constraint) pairs of a tuning sample with p̂ < α − `flag_se` · SE, with p̂.
pub fn named_constraints(v: &Verification, flag_se: f64) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for s in &v.steps {
        for (j, ((p, se), a)) in s
            .probability
            .iter()
            .zip(&s.standard_error)
            .zip(&s.alpha)
            .enumerate()
        {
            if *p < *a - flag_se * *se {
                out.push((s.step, j, *p));
            }
        }
    }
    out
}
