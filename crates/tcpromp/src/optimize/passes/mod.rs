//! Re-detection passes: Algorithm 1 applied again to its own refitted result, shared by the
//! task-space problems ([`super::task_space`]) and the robot's joint-space ProMPs
//! ([`super::robot`]).
//!
//! The refit (Optimisation 2) changes the marginals of every step, so a step that Algorithm 1
//! did not optimise (or left just at α) can violate its constraints in the refitted ProMP. A pass
//! takes the refitted ProMP as the initial one, re-detects the feature steps there (some F_j
//! below α_j − slack), optimises them with the KL to the pass's initial marginals, and refits
//! from the pass's weights. The passes stop as soon as no step violates
//! ([`PassStop::NoViolation`]), after [`PassOptions::rounds`] further passes
//! ([`PassStop::Budget`]), when a refitted covariance cannot start another pass
//! ([`PassStop::NotPositiveDefinite`]), or (robot) when a step ends `Infeasible` in two passes
//! in a row without halving its shortfall ([`PassStop::Infeasible`]: Optimisation 1 gets no
//! closer to that step's constraints, so more passes only shrink the other steps' variance; on
//! Table 4 such problems ran out the 60-pass budget in 12–58 s and failed their verification
//! all the same). On the robot path three rules for a step that Optimisation 1 leaves short
//! ([`LeftShortOptions`], all on by default) come first: a result further from its constraints
//! than its start is no refit target ([`no_harm`]); a step left short is optimised again with a
//! doubled budget, up to [`DEFAULT_ESCALATIONS`] times ([`escalated_budget`]), and only steps
//! at the largest budget can stall the passes; a feature step the passes moved further from its
//! constraints than the prior is optimised from the prior's marginals again
//! ([`LeftShortOptions::fresh_start`]). Re-optimising a newly violating step from its *first*
//! initial marginals would change nothing: those meet the constraints, so they are that step's
//! optimum; the pass's own initial marginals are what moved.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | t | `step` | time step |
//! | (μ_t^p, σ_t^p) | `initial` | the marginals a pass starts from (pass 1: the prior's) |
//! | (μ_t*, σ_t*) | `StepReport::{mu, sigma}` | a step's optimum in that pass |
//! | ω | [`PassOptions::overrelaxation`] | the refit target of a later pass's step: μ^p + ω(μ* − μ^p), σ^p (σ*/σ^p)^ω |
//! | ρ, T, A | `Asked::secant` | a step's measured reach, asked and achieved change ([`PassOptions::secant`]) |
//! | slack | [`redetect_slack`] | the allowance of the later passes' detection |
//! | k | `LeftShort::count` | passes in a row a step ended `Infeasible`; its budget is 2^min(k, escalations) times the step's |
//!
//! Why ω > 1: the refit reaches only about half of one step's change (its neighbours keep their
//! marginals and the fit is tied to the prior), so with ω = 1 the passes close the remaining
//! shortfall geometrically (6–60 passes on `problems/`); ω = 2 needs 2–11.
//!
//! Secant targets ([`PassOptions::secant`], off by default): instead of the fixed ω, a step
//! that was a refit target in the previous pass gets ω = 1/ρ from the reach ρ = Σ A T / Σ T²
//! that refit achieved at it (T the asked change per dof, A the achieved one; means and log σ
//! each their own ρ), bounded to [1, [`PassOptions::max_overrelaxation`]]. On Table 4 (32
//! problems, seed 7) 5.75 passes instead of 6.91 at 0.001 less range kept with the symmetric
//! refit, but with the refit weighting variances above their targets
//! ([`super::refit::RefitOptions::above_weight`] 2 or 4) it added passes (4.19 → 4.50,
//! 3.06 → 3.81; a guess at why: the means' measured reach is 1, so their targets lose the
//! fixed ω's overshoot); at the default 1.5, 4.84 passes instead of 5.06 at 4 % more
//! evaluations on 32 problems; on all 120, 4.78 passes and 120/120 verified on seed 7 but
//! 116/120 on the held-out seed 11 (117 without it). An option (BENCHMARKS.md, session 10
//! `t4pass`).

use super::refit::RefitResult;
use super::{Algorithm1Options, Marginals, StepReport, optimize_step, step};
use crate::Result;
use crate::constraints::ConstraintSet;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

mod left_short;
#[cfg(test)]
mod tests;

pub use left_short::{
    DEFAULT_ESCALATIONS, DEFAULT_FRESH_STARTS, LeftShortOptions, escalated_budget, no_harm,
};
use left_short::{LeftShort, stalled};

/// Default bound on re-detection passes ([`PassOptions::rounds`]); the passes stop as soon as
/// no step violates, which on `problems/` takes 6–40 passes.
pub const DEFAULT_REDETECT_ROUNDS: usize = 60;

/// Re-detection passes count a step as violating when some F_j < α_j − max(tol, this share of
/// 1 − α_j): for the repellers of the task-space problems (α = 0.999) 10⁻⁵, for ranges, walls
/// and waypoints (α = 0.95) 5·10⁻⁴. The first pass uses the paper's F_j < α_j. The slack must
/// stay well inside the sampling verification's 3 SE (≈ 2·10⁻³ at α = 0.95 with 10⁵ samples): at
/// 1/10 the passes stopped at F ≈ 0.945 and the verification rightly failed the result.
pub const REDETECT_SHARE: f64 = 0.01;

/// A step that ends `Infeasible` in two passes in a row stops the passes
/// ([`PassStop::Infeasible`]) unless its worst shortfall max_j (α_j − F_j) fell below this share
/// of the previous pass's. On Table 4 the structural cases end at F = 0 (shortfall 0.95) in both
/// passes; steps that later converge shrink theirs (9·10⁻² → 2·10⁻²).
pub const STALL_SHARE: f64 = 0.5;

/// Settings of the re-detection passes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PassOptions {
    /// Further passes after the first (0: the paper's single pass).
    pub rounds: usize,
    /// ω of the later passes' refit targets (module header); 1 in the paper's reading. With
    /// [`PassOptions::secant`] the ω of a step that has no measured reach.
    pub overrelaxation: f64,
    /// ω of the first pass's refit targets; 1 (the default) is the paper's reading.
    #[serde(default = "one")]
    pub first_overrelaxation: f64,
    /// Secant targets (module header, "Secant targets"): a step that was a refit target in the
    /// previous pass gets ω = 1/ρ from the reach ρ that refit was measured to achieve at it,
    /// within [1, [`PassOptions::max_overrelaxation`]]; off: the fixed ω of every later pass.
    #[serde(default)]
    pub secant: bool,
    /// Upper bound of a secant ω (a step whose refit barely moved is not extrapolated without
    /// bound).
    #[serde(default = "default_max_overrelaxation")]
    pub max_overrelaxation: f64,
}

fn one() -> f64 {
    1.0
}

/// [`PassOptions::max_overrelaxation`]'s default.
pub const DEFAULT_MAX_OVERRELAXATION: f64 = 4.0;

fn default_max_overrelaxation() -> f64 {
    DEFAULT_MAX_OVERRELAXATION
}

impl Default for PassOptions {
    /// [`DEFAULT_REDETECT_ROUNDS`] passes, ω = 2.
    fn default() -> Self {
        Self {
            rounds: DEFAULT_REDETECT_ROUNDS,
            overrelaxation: 2.0,
            first_overrelaxation: 1.0,
            secant: false,
            max_overrelaxation: DEFAULT_MAX_OVERRELAXATION,
        }
    }
}

impl PassOptions {
    /// The paper's single pass.
    pub fn single() -> Self {
        Self {
            rounds: 0,
            overrelaxation: 1.0,
            first_overrelaxation: 1.0,
            secant: false,
            max_overrelaxation: DEFAULT_MAX_OVERRELAXATION,
        }
    }
}

/// Why the passes ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PassStop {
    /// [`PassOptions::rounds`] further passes were done (always the case for 0).
    Budget,
    /// No step violates its constraints at the refitted marginals.
    NoViolation,
    /// The refitted covariance has no Cholesky factor, so it cannot be the next pass's prior.
    NotPositiveDefinite,
    /// A step ended `Infeasible` in two passes in a row (from two different starts) without
    /// halving its shortfall ([`STALL_SHARE`]): Optimisation 1 does not get closer to its
    /// constraints, so further passes would only shrink the other steps' variance (only
    /// problems whose [`PassProblem::stop_on_repeated_infeasible`] says so).
    Infeasible,
    /// Task-space problems: several refits in a row did not improve on the best one (fewer
    /// violating steps, else less KL), so the passes were running away; the result is the best
    /// refit (`task_space::STALL_PATIENCE`).
    Stalled,
}

/// The slack of the detection test: 0 in the first pass (`tol` = 0, the paper's F_j < α_j), else
/// max(`tol`, [`REDETECT_SHARE`] · (1 − α_j)), so a step the refit leaves a hair short is not
/// optimised again and again.
pub fn redetect_slack(tol: f64, alpha: f64) -> f64 {
    if tol > 0.0 {
        tol.max(REDETECT_SHARE * (1.0 - alpha))
    } else {
        0.0
    }
}

/// Whether some constraint of `set` at step `t` of `m` has F_j < α_j − [`redetect_slack`]
/// (or a non-finite F_j).
pub fn violating(
    set: &dyn ConstraintSet,
    alpha: &[f64],
    m: &Marginals,
    t: usize,
    tol: f64,
) -> bool {
    let p = step::probabilities(set, &m.mu_at(t), &m.sigma_at(t));
    p.iter()
        .zip(alpha)
        .any(|(p, a)| *p < *a - redetect_slack(tol, *a) || !p.is_finite())
}

/// What the passes need from a problem: its constraint sets, an optional revision of a pass's
/// step results, and the refit.
pub trait PassProblem: Sync {
    /// What a refit produces and the next pass starts from (the weight distribution).
    type Model;
    /// Number of steps.
    fn n_steps(&self) -> usize;
    /// Prepares the constraint sets of a pass that starts from `initial` (called before the
    /// detection of every pass, and for the test after the last refit).
    fn begin_pass(&mut self, initial: &Marginals);
    /// The constraint set of step `t` in the current pass and each constraint's α_j.
    fn set(&self, t: usize) -> (&dyn ConstraintSet, &[f64]);
    /// A chance to replace, drop or add some of the pass's step results before the refit
    /// targets are built (the task-space problems choose the obstacles' sides from the first
    /// pass and retry a step without its range constraints); default: none.
    fn revise(
        &mut self,
        _initial: &Marginals,
        _reports: &mut Vec<StepReport>,
        _opts: &Algorithm1Options,
    ) {
    }
    /// The violating steps of `m` (ascending) when the problem knows them already (the
    /// task-space problems evaluate every step in [`PassProblem::marginals`]); default: `None`,
    /// the passes test every step's [`PassProblem::set`] ([`violating`]).
    fn violating_steps(&self, _m: &Marginals, _tol: f64) -> Option<Vec<usize>> {
        None
    }
    /// Optimisation 2 from `model` to `targets`.
    ///
    /// # Errors
    /// The refit's errors.
    fn refit(&self, model: &Self::Model, targets: &Marginals)
    -> Result<(Self::Model, RefitResult)>;
    /// The marginals of a refitted model, `None` when it cannot start another pass.
    fn marginals(&self, model: &Self::Model) -> Option<Marginals>;
    /// Whether the passes end ([`PassStop::Infeasible`]) when a step ends `Infeasible` in two
    /// passes in a row; default: no (the task-space problems retry such steps in
    /// [`PassProblem::revise`]).
    fn stop_on_repeated_infeasible(&self) -> bool {
        false
    }
}

/// What the passes produced.
#[derive(Debug, Clone)]
pub struct PassesOutcome<M> {
    /// The last refitted model.
    pub model: M,
    /// The last refit and its residuals.
    pub refit: RefitResult,
    /// The per-step reports of every pass, pass by pass (a step optimised in two passes has two).
    pub reports: Vec<StepReport>,
    /// Number of steps optimised in each pass.
    pub steps_per_pass: Vec<usize>,
    /// Why the passes ended.
    pub stop: PassStop,
    /// The first pass's optimised marginals (the refit targets of the paper's single pass).
    pub first_pass_marginals: Marginals,
    /// Wall-clock time of the per-step optimisations summed over the passes (s).
    pub time_optimization1_s: f64,
    /// Wall-clock time of the refits summed over the passes (s).
    pub time_refit_s: f64,
    /// Wall-clock time of the detection tests summed over the passes (s).
    pub time_detection_s: f64,
}

/// Runs Algorithm 1 from `model` (whose marginals are `initial`), then the re-detection passes
/// of `passes` (module header). Steps run in parallel unless `opts.sequential`. A later pass
/// whose refit fails ends the passes with the last refit ([`PassStop::NotPositiveDefinite`]).
///
/// # Errors
/// The first refit's errors.
pub fn run_passes<P: PassProblem>(
    problem: &mut P,
    mut model: P::Model,
    mut initial: Marginals,
    opts: &Algorithm1Options,
    passes: &PassOptions,
) -> Result<PassesOutcome<P::Model>> {
    let n_steps = problem.n_steps();
    let mut tol = 0.0;
    let mut reports: Vec<StepReport> = Vec::new();
    let mut per_pass = Vec::new();
    let mut first_pass_marginals = None;
    let mut prev_fit: Option<RefitResult> = None;
    // The steps that ended Infeasible in the previous pass, with their worst shortfall.
    let mut prev_infeasible: Vec<(usize, f64)> = Vec::new();
    // The left-short rules (robot path only).
    let mut left = LeftShort::new(
        if problem.stop_on_repeated_infeasible() {
            opts.robot_left_short
        } else {
            LeftShortOptions::off()
        },
        &initial,
    );
    let (mut time_optimization1_s, mut time_refit_s, mut time_detection_s) = (0.0, 0.0, 0.0);
    // What each step's last refit target asked for (the secant targets' memory).
    let mut asked = Asked::new(n_steps);
    let t0 = std::time::Instant::now();
    problem.begin_pass(&initial);
    let mut todo: Vec<usize> = detect(problem, &initial, n_steps, tol);
    time_detection_s += t0.elapsed().as_secs_f64();
    loop {
        let t0 = std::time::Instant::now();
        let p = &*problem;
        left.begin_pass(p, &initial, &todo, per_pass.is_empty());
        let run = |&t: &usize| {
            let (set, alpha) = p.set(t);
            let (mu0, sigma0, step_opts) = left.start(t, &initial, &opts.step);
            optimize_step(t, set, &mu0, &sigma0, alpha, &step_opts)
        };
        let mut new: Vec<StepReport> = if opts.sequential {
            todo.iter().map(run).collect()
        } else {
            todo.par_iter().map(run).collect()
        };
        problem.revise(&initial, &mut new, opts);
        per_pass.push(new.len());
        let infeasible = left.stall_candidates(&new);
        let infeasible_again =
            problem.stop_on_repeated_infeasible() && stalled(&prev_infeasible, &infeasible);
        prev_infeasible = infeasible;
        let mut targets = refit_targets(&initial, &new, passes, per_pass.len(), &asked);
        left.end_pass(&mut targets, &initial, &new);
        if first_pass_marginals.is_none() {
            // The paper's single pass: the optimised marginals themselves (ω = 1).
            let mut paper = refit_targets(&initial, &new, &PassOptions::single(), 1, &asked);
            left.end_pass(&mut paper, &initial, &new);
            first_pass_marginals = Some(paper);
        }
        asked.record(&initial, &targets, &new, per_pass.len());
        reports.extend(new);
        time_optimization1_s += t0.elapsed().as_secs_f64();
        let t0 = std::time::Instant::now();
        let refitted_model = problem.refit(&model, &targets);
        time_refit_s += t0.elapsed().as_secs_f64();
        let (next, fit) = match (refitted_model, prev_fit.take()) {
            (Ok(r), _) => r,
            // A later pass's refit failed (its prior, the last refit, has a dof block without a
            // Cholesky factor in rounding): the last refit stands.
            (Err(_), Some(prev)) => {
                return Ok(PassesOutcome {
                    model,
                    refit: prev,
                    reports,
                    steps_per_pass: per_pass,
                    stop: PassStop::NotPositiveDefinite,
                    first_pass_marginals: first_pass_marginals.expect("set in the first pass"),
                    time_optimization1_s,
                    time_refit_s,
                    time_detection_s,
                });
            }
            (Err(e), None) => return Err(e),
        };
        let mut refitted = None;
        let stop = if infeasible_again {
            Some(PassStop::Infeasible)
        } else if per_pass.len() > passes.rounds {
            Some(PassStop::Budget)
        } else {
            let t0 = std::time::Instant::now();
            let stop = match problem.marginals(&next) {
                None => Some(PassStop::NotPositiveDefinite),
                Some(m) => {
                    tol = opts.step.feasibility_tol;
                    problem.begin_pass(&m);
                    todo = detect(problem, &m, n_steps, tol);
                    refitted = Some(m);
                    todo.is_empty().then_some(PassStop::NoViolation)
                }
            };
            time_detection_s += t0.elapsed().as_secs_f64();
            stop
        };
        if let Some(stop) = stop {
            return Ok(PassesOutcome {
                model: next,
                refit: fit,
                reports,
                steps_per_pass: per_pass,
                stop,
                first_pass_marginals: first_pass_marginals.expect("set in the first pass"),
                time_optimization1_s,
                time_refit_s,
                time_detection_s,
            });
        }
        model = next;
        prev_fit = Some(fit);
        initial = refitted.expect("set when the passes go on");
    }
}

/// The violating steps of `m` (ascending).
fn detect<P: PassProblem>(problem: &P, m: &Marginals, n_steps: usize, tol: f64) -> Vec<usize> {
    if let Some(steps) = problem.violating_steps(m, tol) {
        return steps;
    }
    (0..n_steps)
        .into_par_iter()
        .filter(|&t| {
            let (set, alpha) = problem.set(t);
            violating(set, alpha, m, t, tol)
        })
        .collect()
}

/// Below this Σ_k T_k² (T the log-σ or mean change a step's target asked for) a step's
/// measured reach is no information; its ω is the fixed one.
const MIN_ASKED_SQ: f64 = 1e-16;

/// What one step's last refit target asked for: the pass, the marginals it started from and
/// the changes the target asked (mean, log σ; per dof).
struct StepAsk {
    pass: usize,
    mu0: Vec<f64>,
    log_sigma0: Vec<f64>,
    d_mu: Vec<f64>,
    d_log_sigma: Vec<f64>,
}

/// Every step's last refit target ([`PassOptions::secant`]).
struct Asked(Vec<Option<StepAsk>>);

impl Asked {
    fn new(n_steps: usize) -> Self {
        Self((0..n_steps).map(|_| None).collect())
    }

    /// Records the targets of pass `pass` at the steps optimised in it.
    fn record(
        &mut self,
        initial: &Marginals,
        targets: &Marginals,
        new: &[StepReport],
        pass: usize,
    ) {
        for r in new {
            let t = r.step;
            let n = initial.n_dofs();
            self.0[t] = Some(StepAsk {
                pass,
                mu0: (0..n).map(|k| initial.mu[(t, k)]).collect(),
                log_sigma0: (0..n).map(|k| initial.sigma[(t, k)].ln()).collect(),
                d_mu: (0..n)
                    .map(|k| targets.mu[(t, k)] - initial.mu[(t, k)])
                    .collect(),
                d_log_sigma: (0..n)
                    .map(|k| (targets.sigma[(t, k)] / initial.sigma[(t, k)]).ln())
                    .collect(),
            });
        }
    }

    /// The secant ω of step `t` in pass `pass` (mean, log σ) from the reach its last refit,
    /// that of the previous pass, achieved by `now` (that refit's marginals): ρ = Σ A T / Σ T²
    /// over the dofs (T the asked change, A the achieved one), ω = 1/ρ within [1, ω_max];
    /// `None` for a quantity without a measurement (no target in the previous pass, nothing
    /// asked, a reach ≤ 0 or not finite).
    fn secant(
        &self,
        t: usize,
        now: &Marginals,
        pass: usize,
        max: f64,
    ) -> (Option<f64>, Option<f64>) {
        let Some(a) = self.0[t].as_ref().filter(|a| a.pass + 1 == pass) else {
            return (None, None);
        };
        let omega = |asked: &[f64], achieved: &dyn Fn(usize) -> f64| {
            let (mut at, mut tt) = (0.0, 0.0);
            for (k, d) in asked.iter().enumerate() {
                at += achieved(k) * d;
                tt += d * d;
            }
            let rho = at / tt;
            (tt > MIN_ASKED_SQ && rho.is_finite() && rho > 0.0).then(|| (1.0 / rho).clamp(1.0, max))
        };
        (
            omega(&a.d_mu, &|k| now.mu[(t, k)] - a.mu0[k]),
            omega(&a.d_log_sigma, &|k| {
                now.sigma[(t, k)].ln() - a.log_sigma0[k]
            }),
        )
    }
}

/// The refit targets of pass `pass` (1-based): `initial` with each optimised step's marginals
/// over-relaxed, μ^p + ω(μ* − μ^p) and σ^p (σ*/σ^p)^ω; ω is
/// [`PassOptions::first_overrelaxation`] in the first pass, [`PassOptions::overrelaxation`] in
/// the later ones, or with [`PassOptions::secant`] the step's secant ω where it has one.
fn refit_targets(
    initial: &Marginals,
    new: &[StepReport],
    passes: &PassOptions,
    pass: usize,
    asked: &Asked,
) -> Marginals {
    let mut targets = initial.clone();
    let fixed = if pass > 1 {
        passes.overrelaxation
    } else {
        passes.first_overrelaxation
    };
    for r in new {
        let (w_mu, w_sigma) = if passes.secant && pass > 1 {
            let (m, s) = asked.secant(r.step, initial, pass, passes.max_overrelaxation);
            (m.unwrap_or(fixed), s.unwrap_or(fixed))
        } else {
            (fixed, fixed)
        };
        for k in 0..initial.n_dofs() {
            let (m0, s0) = (initial.mu[(r.step, k)], initial.sigma[(r.step, k)]);
            targets.mu[(r.step, k)] = m0 + w_mu * (r.mu[k] - m0);
            targets.sigma[(r.step, k)] = s0 * (w_sigma * (r.sigma[k] / s0).ln()).exp();
        }
    }
    targets
}
