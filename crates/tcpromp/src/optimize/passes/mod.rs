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
//! | slack | [`redetect_slack`] | the allowance of the later passes' detection |
//! | k | `LeftShort::count` | passes in a row a step ended `Infeasible`; its budget is 2^min(k, escalations) times the step's |
//!
//! Why ω > 1: the refit reaches only about half of one step's change (its neighbours keep their
//! marginals and the fit is tied to the prior), so with ω = 1 the passes close the remaining
//! shortfall geometrically (6–60 passes on `problems/`); ω = 2 needs 2–11.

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
    /// ω of the later passes' refit targets (module header); 1 in the paper's reading.
    pub overrelaxation: f64,
}

impl Default for PassOptions {
    /// [`DEFAULT_REDETECT_ROUNDS`] passes, ω = 2.
    fn default() -> Self {
        Self {
            rounds: DEFAULT_REDETECT_ROUNDS,
            overrelaxation: 2.0,
        }
    }
}

impl PassOptions {
    /// The paper's single pass.
    pub fn single() -> Self {
        Self {
            rounds: 0,
            overrelaxation: 1.0,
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
        let mut targets = initial.clone();
        let w = if per_pass.len() > 1 {
            passes.overrelaxation
        } else {
            1.0
        };
        for r in &new {
            for k in 0..initial.n_dofs() {
                let (m0, s0) = (initial.mu[(r.step, k)], initial.sigma[(r.step, k)]);
                targets.mu[(r.step, k)] = m0 + w * (r.mu[k] - m0);
                targets.sigma[(r.step, k)] = s0 * (w * (r.sigma[k] / s0).ln()).exp();
            }
        }
        left.end_pass(&mut targets, &initial, &new);
        if first_pass_marginals.is_none() {
            first_pass_marginals = Some(targets.clone());
        }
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
