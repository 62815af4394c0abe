//! Algorithm 1 on a joint-space ProMP under a task's robot chance constraints (joint ranges,
//! waypoints, walls, repellers of `crate::constraints`): Optimisation 1 at the feature steps,
//! then the refit into an optimised ProMP (paper Algorithm 1, method.md §6).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (μ_w⁰, Σ_w⁰) | `promp` | initial ProMP |
//! | (μ_t⁰, σ_t⁰) | `initial` | its marginals |
//! | F_{k,t} | `task.for_step(t, …)` | the step's chance constraints |
//! | (μ_w*, Σ_w*) | [`PrompOptimization::promp`] | optimised ProMP |
//! | range kept | [`range_kept`] | share of the original 2σ ranges kept (Table 4's "loss") |
//! | m | [`VerifiedTargets::margin`] | target margin of the verified path |
//! | α'_{t,j} | `RobotPasses::alpha` | a constraint's target in the passes: α + m, raised by the sampling rounds |
//! | p̂_{t,j} | `Verification::steps` of the tuning sample | sampled share that holds |
//!
//! After the refit, Algorithm 1 is applied again to its own result ([`super::passes`], settings in
//! [`Algorithm1Options::redetect`]): a step the refit moved out of its constraints (one that was
//! not a feature step, or one left at α) is re-detected at the refitted marginals, optimised from
//! there, and the ProMP refitted, until no step violates. The constraints (ranges learned from the
//! initial ProMP) stay those of the first pass.
//!
//! Every result ends with the sampling verification of the optimised ProMP
//! ([`super::verify::verify_robot`]): whole joint trajectories sampled from (μ_w*, Σ_w*), every
//! constraint at every step. [`PrompOptimization::verification`] is the verdict;
//! [`MarginalsResult::estimated_all_feasible`] only the moment-matched estimate of Optimisation 1.
//!
//! The verified path ([`optimize_promp_with`]) adds two rules aimed at that verification
//! ([`VerifiedTargets`], both on by default; [`optimize_promp_unverified`], Algorithm 2's
//! offline phase, keeps the plain α): a **target margin**, every constraint optimised and
//! accepted at α_j + m with m one standard error of the verification, √(α_j(1 − α_j)/n), since
//! the passes leave active constraints at α_j − slack and a joint range's moment value is exact,
//! so what is left between it and the verdict is the verification's own sampling error; and
//! **sampling rounds**, an independent seeded sample of the result (a tuning sample on another
//! seed than the verification's, so the verdict is not what the rounds were tuned on) that names
//! the constraints whose sampled p̂ falls below α_j − SE, i.e. whose moment-matched estimate is
//! optimistic there: each of those gets its target raised by its sampled shortfall from
//! α_j + m, the passes run again from the result, and the candidate is kept only when its
//! tuning sample is better ([`sampling_score`]), at most [`VerifiedTargets::sampling_rounds`]
//! times.

use super::passes::{PassProblem, PassStop, PassesOutcome, run_passes, violating};
use super::promp::{initial_marginals, refit_promp};
use super::refit::{ParameterCount, RefitOptions, RefitResult};
use super::verify::{Verification, VerifyOptions, verify_robot};
use super::{Algorithm1Options, Marginals, MarginalsResult};
use crate::constraints::{self, ConstraintSet, TaskConstraints};
use crate::promp::ProMp;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

mod verified;
pub use verified::{
    DEFAULT_MARGIN_SE, DEFAULT_SAMPLING_ROUNDS, SamplingRounds, TUNING_SEED_XOR, VerifiedTargets,
    named_constraints, needs_fallback, raised_target_cap, sampling_score, scores_better,
};

/// What Algorithm 1 produced for a ProMP, with its sampling verification.
pub type PrompOptimization = RobotOptimization<Verification>;

/// What Algorithm 1 produced for a ProMP; `V` is the verification's verdict
/// ([`PrompOptimization`]) or [`NotVerified`] ([`UnverifiedOptimization`]).
#[derive(Debug, Clone)]
pub struct RobotOptimization<V> {
    /// The optimised ProMP (μ_w*, Σ_w*).
    pub promp: ProMp,
    /// Optimisation 1: the steps optimised in some pass (ascending), the per-step reports of
    /// every pass (pass by pass), and the first pass's optimised marginals.
    pub marginals: MarginalsResult,
    /// Optimisation 2: the last refit and its residuals.
    pub refit: RefitResult,
    /// Number of steps optimised in each pass (length 1 without re-detection).
    pub steps_per_pass: Vec<usize>,
    /// Why the re-detection passes ended.
    pub redetect_stop: PassStop,
    /// Wall-clock time of the refits, summed over the passes (s).
    pub time_refit_s: f64,
    /// Wall-clock time of the re-detection tests, summed over the passes (s).
    pub time_detection_s: f64,
    /// Parameter counts (the paper's way and in full).
    pub parameters: ParameterCount,
    /// Share of the initial 2σ ranges kept by the optimised ProMP.
    pub range_kept: f64,
    /// Wall-clock time of Optimisation 1 (s), summed over the passes.
    pub time_optimization1_s: f64,
    /// Wall-clock time of Optimisations 1 and 2 and the re-detection passes (s), the
    /// verification excluded.
    pub time_s: f64,
    /// Wall-clock time of the sampling verification (s; 0 before it ran).
    pub time_verification_s: f64,
    /// The verified path's sampling rounds ([`VerifiedTargets::sampling_rounds`]): rounds whose
    /// candidate was kept, rounds run, and the constraints the tuning samples named.
    pub sampling: SamplingRounds,
    /// The sampling verification of the optimised ProMP: the verdict a success rests on
    /// ([`NotVerified`] until [`RobotOptimization::verify`] ran).
    pub verification: V,
}

/// Algorithm 1's result before the sampling verification ([`optimize_promp_unverified`]): the
/// optimised ProMP and what the passes did, with no verdict on the ProMP. Its type says so, and
/// [`RobotOptimization::verify`] turns it into a [`PrompOptimization`]. For callers that use the
/// optimised ProMP only as a prior and check what they execute themselves (Algorithm 2's bands
/// and initial values, every execution through the ground-truth check).
pub type UnverifiedOptimization = RobotOptimization<NotVerified>;

/// The verification slot of an [`UnverifiedOptimization`]: nothing has been sampled yet; it keeps
/// the initial marginals the verification's constraints are built from.
#[derive(Debug, Clone)]
pub struct NotVerified {
    initial: Marginals,
}

impl UnverifiedOptimization {
    /// Runs the sampling verification of the optimised ProMP with `verify_opts` against `task`'s
    /// constraints built from the initial marginals (the same `task` the optimisation ran on).
    ///
    /// # Errors
    /// Every error of [`verify_robot`] (fewer than [`super::verify::MIN_SAMPLES`] samples).
    pub fn verify(
        self,
        task: &TaskConstraints,
        verify_opts: &VerifyOptions,
    ) -> Result<PrompOptimization> {
        let t0 = std::time::Instant::now();
        let verification =
            verify_robot(&self.promp, task, &self.verification.initial, verify_opts)?;
        Ok(PrompOptimization {
            verification,
            time_verification_s: t0.elapsed().as_secs_f64(),
            promp: self.promp,
            marginals: self.marginals,
            refit: self.refit,
            steps_per_pass: self.steps_per_pass,
            redetect_stop: self.redetect_stop,
            time_refit_s: self.time_refit_s,
            time_detection_s: self.time_detection_s,
            parameters: self.parameters,
            range_kept: self.range_kept,
            time_optimization1_s: self.time_optimization1_s,
            time_s: self.time_s,
            sampling: self.sampling,
        })
    }
}

/// The report part of [`PrompOptimization`], for files.
#[derive(Debug, Clone, Serialize)]
pub struct PrompOptimizationReport<'a> {
    /// Feature steps.
    pub feature_steps: &'a [usize],
    /// Per feature step: status, iterations, probabilities, KL.
    pub steps: &'a [super::StepReport],
    /// An estimate, not a check: true when no feature step of Optimisation 1 ended
    /// `Infeasible` or `NumericalFailure` by its moment-matched probabilities.
    pub estimated_all_feasible: bool,
    /// The sampling verification of the optimised ProMP (`passed` is the verdict).
    pub verification: &'a Verification,
    /// Refit residuals (the last refit).
    pub refit: &'a RefitResult,
    /// Steps optimised in each re-detection pass.
    pub steps_per_pass: &'a [usize],
    /// Why the passes ended.
    pub redetect_stop: PassStop,
    /// Parameter counts.
    pub parameters: ParameterCount,
    /// Share of the initial 2σ ranges kept.
    pub range_kept: f64,
    /// Time of Optimisation 1 (s), summed over the passes.
    pub time_optimization1_s: f64,
    /// Time of the refits (s), summed over the passes.
    pub time_refit_s: f64,
    /// Time of Optimisations 1 and 2 with the passes (s), the verification excluded.
    pub time_s: f64,
    /// Time of the sampling verification (s).
    pub time_verification_s: f64,
    /// The sampling rounds of the verified path (tuning samples, not the verification).
    pub sampling: &'a SamplingRounds,
}

impl PrompOptimization {
    /// The serialisable report.
    pub fn report(&self) -> PrompOptimizationReport<'_> {
        PrompOptimizationReport {
            feature_steps: &self.marginals.feature_steps,
            steps: &self.marginals.reports,
            estimated_all_feasible: self.marginals.estimated_all_feasible(),
            verification: &self.verification,
            refit: &self.refit,
            steps_per_pass: &self.steps_per_pass,
            redetect_stop: self.redetect_stop,
            parameters: self.parameters,
            range_kept: self.range_kept,
            time_optimization1_s: self.time_optimization1_s,
            time_refit_s: self.time_refit_s,
            time_s: self.time_s,
            time_verification_s: self.time_verification_s,
            sampling: &self.sampling,
        }
    }
}

/// Share of the original ranges [μ⁰ − 2σ⁰, μ⁰ + 2σ⁰] covered by [μ − 2σ, μ + 2σ], averaged over
/// all steps and dofs (1 = nothing lost).
///
/// # Errors
/// [`Error::DimensionMismatch`] when the shapes differ.
pub fn range_kept(initial: &Marginals, optimized: &Marginals) -> Result<f64> {
    if initial.mu.shape() != optimized.mu.shape() {
        return Err(Error::DimensionMismatch {
            what: "optimised marginals (n_steps × n_dofs)".into(),
            expected: initial.mu.len(),
            found: optimized.mu.len(),
        });
    }
    let mut sum = 0.0;
    for (i, (&m0, &s0)) in initial.mu.iter().zip(initial.sigma.iter()).enumerate() {
        let (m, s) = (optimized.mu[i], optimized.sigma[i]);
        let overlap =
            ((m0 + 2.0 * s0).min(m + 2.0 * s) - (m0 - 2.0 * s0).max(m - 2.0 * s)).max(0.0);
        sum += overlap / (4.0 * s0);
    }
    Ok(sum / initial.mu.len() as f64)
}

/// The verification settings of [`optimize_promp`]: [`super::verify::MIN_SAMPLES`] joint
/// trajectories (every step's forward kinematics and clearances on each), seed 1, k = 3.
pub fn default_verify_options() -> VerifyOptions {
    VerifyOptions {
        n_samples: super::verify::MIN_SAMPLES,
        ..VerifyOptions::default()
    }
}

/// Runs Algorithm 1 on `promp` under `task` (its chain must have the ProMP's dofs), then the
/// sampling verification with [`default_verify_options`].
///
/// # Errors
/// As [`optimize_promp_with`].
pub fn optimize_promp(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
) -> Result<PrompOptimization> {
    optimize_promp_with(promp, task, opts, refit_opts, &default_verify_options())
}

/// Runs Algorithm 1 on `promp` under `task` with the verified path's rules of
/// `opts.robot_verified` (module header: the target margin for `verify_opts.n_samples`, the
/// sampling rounds on tuning samples of another seed), then the sampling verification of the
/// optimised ProMP with `verify_opts` against the constraints built from the initial marginals.
///
/// # Errors
/// [`Error::DimensionMismatch`] when the task's robot has another number of dofs; every error
/// of [`TaskConstraints::for_step`] (a learned range outside the hardware limits) and of the
/// refit and of the verification (fewer than [`super::verify::MIN_SAMPLES`] samples). Steps that
/// cannot meet their constraints are reported, not errors; so is a failed verification.
pub fn optimize_promp_with(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
    verify_opts: &VerifyOptions,
) -> Result<PrompOptimization> {
    let rules = opts.robot_verified;
    let margin = rules.margin(task.alpha, verify_opts.n_samples);
    let with_rounds = |margin: f64| -> Result<UnverifiedOptimization> {
        let r = run_robot(promp, task, opts, refit_opts, margin)?;
        if rules.sampling_rounds > 0 && r.redetect_stop == PassStop::NoViolation {
            sampling_rounds(r, task, opts, refit_opts, verify_opts, margin)
        } else {
            Ok(r)
        }
    };
    let wall = std::time::Instant::now();
    let mut r = with_rounds(margin)?;
    let short = |r: &UnverifiedOptimization| needs_fallback(r.sampling.score);
    if rules.plain_fallback && margin > 0.0 && short(&r) {
        let plain = with_rounds(0.0)?;
        let keep = scores_better(plain.sampling.score, r.sampling.score);
        let mut sampling = if keep {
            let mut s = plain.sampling.clone();
            s.named.splice(0..0, r.sampling.named.iter().cloned());
            s.rounds += r.sampling.rounds;
            s.kept += r.sampling.kept;
            s
        } else {
            r.sampling.clone()
        };
        if keep {
            r = plain;
        }
        sampling.fallback = (true, keep);
        r.sampling = sampling;
    }
    r.sampling.time_s = (wall.elapsed().as_secs_f64() - r.time_s).max(0.0);
    r.verify(task, verify_opts)
}

/// Runs Algorithm 1 on `promp` under `task` without the sampling verification: the optimised
/// ProMP is not called feasible by anything in the result ([`UnverifiedOptimization::verify`]
/// gives the verdict). The constraints are met at α (no [`VerifiedTargets`]).
///
/// # Errors
/// As [`optimize_promp_with`], except the verification's.
pub fn optimize_promp_unverified(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
) -> Result<UnverifiedOptimization> {
    run_robot(promp, task, opts, refit_opts, 0.0)
}

/// The robot path's step settings: `opts` with its robot budgets and tolerances in `step`.
fn robot_options(opts: &Algorithm1Options) -> Algorithm1Options {
    let mut opts = opts.clone();
    opts.step.line_search_evaluations = opts.robot_line_search_evaluations;
    opts.step.max_evaluations = opts.robot_max_evaluations;
    opts.step.lbfgs.grad_tol = opts.robot_grad_tol;
    opts.step.budget_lookahead = opts.robot_budget_lookahead;
    opts
}

/// Algorithm 1 with the passes, every constraint's target α + `margin`.
fn run_robot(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
    margin: f64,
) -> Result<UnverifiedOptimization> {
    if task.chain.n_dofs() != promp.n_dofs() {
        return Err(Error::DimensionMismatch {
            what: "robot dofs vs ProMP dofs".into(),
            expected: promp.n_dofs(),
            found: task.chain.n_dofs(),
        });
    }
    if let Some(w) = task.waypoints.iter().find(|w| w.step >= promp.n_steps()) {
        return Err(Error::invalid(
            "waypoint step",
            format!(
                "step {} but the ProMP has {} steps",
                w.step,
                promp.n_steps()
            ),
        ));
    }
    if !(task.alpha > 0.0 && task.alpha < 1.0) {
        return Err(Error::invalid(
            "alpha",
            format!("{} is not a probability in (0, 1)", task.alpha),
        ));
    }
    let start = std::time::Instant::now();
    let opts = &robot_options(opts);
    let initial = initial_marginals(promp)?;
    let sets = task.for_steps(&initial.mu, &initial.sigma)?;
    let target = (task.alpha + margin).min(raised_target_cap(task.alpha));
    let mut problem = RobotPasses {
        alpha: sets
            .iter()
            .map(|s| vec![target; s.n_constraints()])
            .collect(),
        sets: &sets,
        refit_opts,
        detection_tol: 0.0,
    };
    let out = run_passes(
        &mut problem,
        promp.clone(),
        initial.clone(),
        opts,
        &opts.redetect,
    )?;
    let time_s = start.elapsed().as_secs_f64();
    let optimized = out.model;
    let range_kept = range_kept(&initial, &initial_marginals(&optimized)?)?;
    let mut feature_steps: Vec<usize> = out.reports.iter().map(|r| r.step).collect();
    feature_steps.sort_unstable();
    feature_steps.dedup();
    Ok(UnverifiedOptimization {
        verification: NotVerified { initial },
        time_verification_s: 0.0,
        parameters: ParameterCount::new(promp.n_dofs(), promp.n_basis(), out.reports.len()),
        promp: optimized,
        marginals: MarginalsResult {
            marginals: out.first_pass_marginals,
            feature_steps,
            reports: out.reports,
        },
        refit: out.refit,
        steps_per_pass: out.steps_per_pass,
        redetect_stop: out.stop,
        range_kept,
        time_optimization1_s: out.time_optimization1_s,
        time_refit_s: out.time_refit_s,
        time_detection_s: out.time_detection_s,
        time_s,
        sampling: SamplingRounds::default(),
    })
}

/// The sampling rounds of the verified path (module header, [`VerifiedTargets`]): from the
/// passes' result `r`, at most `sampling_rounds` times, a tuning sample (seed
/// `verify_opts.seed ^` [`TUNING_SEED_XOR`], `verify_opts.n_samples` samples) names the
/// constraints with p̂ < α − `flag_se` · SE; each named constraint's target α'_{t,j} (α + m at
/// first) is raised by α + m − p̂, capped at [`raised_target_cap`]; the passes run again from
/// the current ProMP with those targets (detection with the later passes' slack from the
/// start); the candidate is kept when its tuning sample scores better ([`sampling_score`]),
/// else the rounds end with the current result.
fn sampling_rounds(
    mut r: UnverifiedOptimization,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
    verify_opts: &VerifyOptions,
    margin: f64,
) -> Result<UnverifiedOptimization> {
    let rules = opts.robot_verified;
    let tune_opts = VerifyOptions {
        seed: verify_opts.seed ^ TUNING_SEED_XOR,
        ..*verify_opts
    };
    let initial = r.verification.initial.clone();
    let sets = task.for_steps(&initial.mu, &initial.sigma)?;
    let base = (task.alpha + margin).min(raised_target_cap(task.alpha));
    let mut alpha: Vec<Vec<f64>> = sets.iter().map(|s| vec![base; s.n_constraints()]).collect();
    let mut record = SamplingRounds {
        seed: tune_opts.seed,
        ..SamplingRounds::default()
    };
    let ropts = robot_options(opts);
    let mut tune = verify_robot(&r.promp, task, &initial, &tune_opts)?;
    let mut score = sampling_score(&tune, rules.flag_se);
    for _ in 0..rules.sampling_rounds {
        let named = named_constraints(&tune, rules.flag_se);
        if named.is_empty() {
            break;
        }
        raise_targets(&mut alpha, &named, task.alpha, margin);
        record.rounds += 1;
        record.named.push(
            named
                .iter()
                .map(|&(t, j, _)| (t, sets[t].label(j)))
                .collect(),
        );
        let start_marginals = initial_marginals(&r.promp)?;
        let mut problem = RobotPasses {
            alpha: alpha.clone(),
            sets: &sets,
            refit_opts,
            detection_tol: ropts.step.feasibility_tol,
        };
        let t0 = std::time::Instant::now();
        let out = run_passes(
            &mut problem,
            r.promp.clone(),
            start_marginals,
            &ropts,
            &ropts.redetect,
        )?;
        let time_s = t0.elapsed().as_secs_f64();
        let candidate_tune = verify_robot(&out.model, task, &initial, &tune_opts)?;
        let candidate_score = sampling_score(&candidate_tune, rules.flag_se);
        if !scores_better(Some(candidate_score), Some(score)) {
            break;
        }
        record.kept += 1;
        merge_round(&mut r, out, &initial, time_s)?;
        tune = candidate_tune;
        score = candidate_score;
    }
    record.score = Some(score);
    r.sampling = record;
    Ok(r)
}

/// The sampling rounds' raise: each named constraint (step t, index j, tuning p̂) has its target
/// α'_{t,j} raised by its sampled shortfall from α + m, α + m − p̂ (> 0 for a named constraint),
/// capped at [`raised_target_cap`]; the others keep theirs.
pub fn raise_targets(
    targets: &mut [Vec<f64>],
    named: &[(usize, usize, f64)],
    alpha: f64,
    margin: f64,
) {
    for &(t, j, p) in named {
        let raised = targets[t][j] + (alpha + margin - p).max(0.0);
        targets[t][j] = raised.min(raised_target_cap(alpha));
    }
}

/// Appends a kept sampling round's passes to `r`.
fn merge_round(
    r: &mut UnverifiedOptimization,
    out: PassesOutcome<ProMp>,
    initial: &Marginals,
    time_s: f64,
) -> Result<()> {
    r.range_kept = range_kept(initial, &initial_marginals(&out.model)?)?;
    r.promp = out.model;
    r.refit = out.refit;
    r.redetect_stop = out.stop;
    r.steps_per_pass.extend(out.steps_per_pass);
    r.marginals.reports.extend(out.reports);
    r.marginals.feature_steps = r.marginals.reports.iter().map(|s| s.step).collect();
    r.marginals.feature_steps.sort_unstable();
    r.marginals.feature_steps.dedup();
    r.parameters = ParameterCount::new(
        r.promp.n_dofs(),
        r.promp.n_basis(),
        r.marginals.reports.len(),
    );
    r.time_optimization1_s += out.time_optimization1_s;
    r.time_refit_s += out.time_refit_s;
    r.time_detection_s += out.time_detection_s;
    r.time_s += time_s;
    Ok(())
}

/// The robot's problem as seen by the re-detection passes: the constraint sets of the initial
/// ProMP in every pass, the refit of [`refit_promp`].
struct RobotPasses<'a> {
    sets: &'a [constraints::StepConstraints],
    /// α'_{t,j}: every constraint's target in the passes.
    alpha: Vec<Vec<f64>>,
    refit_opts: &'a RefitOptions,
    /// When positive, the detection of every pass, the first included, allows the later passes'
    /// slack ([`super::passes::redetect_slack`] of this): the sampling rounds start from a result
    /// the passes accepted, so only the raised targets are detected. 0: the passes' own detection.
    detection_tol: f64,
}

impl PassProblem for RobotPasses<'_> {
    type Model = ProMp;

    fn n_steps(&self) -> usize {
        self.sets.len()
    }

    fn begin_pass(&mut self, _initial: &Marginals) {}

    fn set(&self, t: usize) -> (&dyn ConstraintSet, &[f64]) {
        (&self.sets[t], &self.alpha[t])
    }

    fn violating_steps(&self, m: &Marginals, tol: f64) -> Option<Vec<usize>> {
        if self.detection_tol <= 0.0 {
            return None;
        }
        let tol = tol.max(self.detection_tol);
        use rayon::prelude::*;
        Some(
            (0..self.sets.len())
                .into_par_iter()
                .filter(|&t| violating(&self.sets[t], &self.alpha[t], m, t, tol))
                .collect(),
        )
    }

    fn refit(&self, model: &ProMp, targets: &Marginals) -> Result<(ProMp, RefitResult)> {
        refit_promp(model, targets, self.refit_opts)
    }

    fn marginals(&self, model: &ProMp) -> Option<Marginals> {
        initial_marginals(model).ok()
    }

    fn stop_on_repeated_infeasible(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests;
