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
use super::{Algorithm1Options, Marginals, StepReport, StepStatus, optimize_step, step};
use crate::Result;
use crate::constraints::ConstraintSet;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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

/// The rules of the robot path for a step that Optimisation 1 leaves short (ends `Infeasible`),
/// [`crate::optimize::Algorithm1Options::robot_left_short`]; each off at its zero value, which
/// gives the passes of [`PassStop::Infeasible`]'s first reading. Used only by problems whose
/// [`PassProblem::stop_on_repeated_infeasible`] says so (the task-space problems keep theirs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LeftShortOptions {
    /// No harm ([`no_harm`]): a step result that ends `Infeasible` with a larger worst shortfall
    /// max_j (α_j − F_j) than its start's is not a refit target: the step keeps the pass's
    /// initial marginals in the refit targets. Its report stays in the outcome.
    pub no_harm: bool,
    /// Budget escalation ([`escalated_budget`]): a step that ended `Infeasible` in each of the
    /// last k passes (k ≤ this) is optimised with 2^k times the evaluation and line-search
    /// budgets; the stall test ([`STALL_SHARE`]) applies only to steps run at the largest
    /// budget. 0: off.
    pub escalations: usize,
    /// Fresh start: in a later pass, a detected step that violated its constraints at the
    /// prior's marginals and whose worst shortfall at the pass's initial marginals exceeds the
    /// prior's (the passes moved it further from its constraints than it started) is optimised
    /// from the prior's marginals, with the KL to them, as in the first pass; its result is its
    /// refit target without over-relaxation. (A step that met its constraints at the prior has
    /// the prior's marginals as its optimum there: starting it over would change nothing.)
    pub fresh_start: bool,
}

impl Default for LeftShortOptions {
    /// Every rule on, [`DEFAULT_ESCALATIONS`] escalations.
    fn default() -> Self {
        Self {
            no_harm: true,
            escalations: DEFAULT_ESCALATIONS,
            fresh_start: true,
        }
    }
}

impl LeftShortOptions {
    /// Every rule off: the stall test after two `Infeasible` passes at the same budget.
    pub fn off() -> Self {
        Self {
            no_harm: false,
            escalations: 0,
            fresh_start: false,
        }
    }
}

/// Default of [`LeftShortOptions::escalations`]: a step left short runs at up to 8 × the step's
/// budgets (800 evaluations, line searches of 64 on the robot path). On Table 4 (main 90634f5 +
/// the builder's blocked-step remake) 2 and 3 gave the same 119/120 on seed 7; on seed 11, 115
/// and 118/120 (BENCHMARKS.md, session 9 section; both seeds informed the choice).
pub const DEFAULT_ESCALATIONS: usize = 3;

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

/// The state of the left-short rules ([`LeftShortOptions`]) across the passes.
struct LeftShort {
    rules: LeftShortOptions,
    /// The first pass's initial marginals (the prior's).
    prior: Marginals,
    /// Per step, the passes in a row it ended `Infeasible`.
    count: Vec<usize>,
    /// The steps of the current pass that start over from the prior ([`LeftShortOptions::fresh_start`]).
    fresh: Vec<bool>,
}

impl LeftShort {
    fn new(rules: LeftShortOptions, prior: &Marginals) -> Self {
        Self {
            rules,
            prior: prior.clone(),
            count: vec![0; prior.n_steps()],
            fresh: vec![false; prior.n_steps()],
        }
    }

    /// Chooses the fresh starts of a pass (never in the first).
    fn begin_pass<P: PassProblem>(
        &mut self,
        problem: &P,
        initial: &Marginals,
        todo: &[usize],
        first: bool,
    ) {
        self.fresh.iter_mut().for_each(|f| *f = false);
        if first || !self.rules.fresh_start {
            return;
        }
        let flags: Vec<bool> = todo
            .par_iter()
            .map(|&t| {
                let (set, alpha) = problem.set(t);
                let short = |m: &Marginals| {
                    let p = step::probabilities(set, &m.mu_at(t), &m.sigma_at(t));
                    worst_probabilities_shortfall(&p, alpha)
                };
                let at_prior = short(&self.prior);
                at_prior > 0.0 && short(initial) > at_prior
            })
            .collect();
        for (&t, f) in todo.iter().zip(flags) {
            self.fresh[t] = f;
        }
    }

    /// Where step `t` starts (and the KL's reference): the pass's initial marginals, or the prior's
    /// for a fresh start; with the budgets escalated for a step left short.
    fn start(
        &self,
        t: usize,
        initial: &Marginals,
        step: &super::StepOptions,
    ) -> (Vec<f64>, Vec<f64>, super::StepOptions) {
        let from = if self.fresh[t] { &self.prior } else { initial };
        let k = self.count[t].min(self.rules.escalations);
        (from.mu_at(t), from.sigma_at(t), escalated_budget(step, k))
    }

    /// The pass's `Infeasible` steps that may stall the passes (those run at the largest budget),
    /// with their worst shortfall; updates the counts.
    fn stall_candidates(&mut self, new: &[StepReport]) -> Vec<(usize, f64)> {
        let out = new
            .iter()
            .filter(|r| r.status == StepStatus::Infeasible)
            .filter(|r| self.count[r.step] >= self.rules.escalations)
            .map(|r| {
                (
                    r.step,
                    worst_probabilities_shortfall(&r.probabilities, &r.alpha),
                )
            })
            .collect();
        let mut count = vec![0; self.count.len()];
        for r in new.iter().filter(|r| r.status == StepStatus::Infeasible) {
            count[r.step] = self.count[r.step] + 1;
        }
        self.count = count;
        out
    }

    /// Overrides the refit targets of the pass's results: a fresh start's result is its own
    /// target (it is not relative to the pass's marginals, so not over-relaxed); a result that
    /// does harm ([`no_harm`]) is replaced by its start.
    fn end_pass(&self, targets: &mut Marginals, initial: &Marginals, new: &[StepReport]) {
        for r in new {
            let from = if self.fresh[r.step] {
                &self.prior
            } else {
                initial
            };
            let (mu, sigma): (Vec<f64>, Vec<f64>) = if self.rules.no_harm && no_harm(r) {
                (from.mu_at(r.step), from.sigma_at(r.step))
            } else if self.fresh[r.step] {
                (r.mu.clone(), r.sigma.clone())
            } else {
                continue;
            };
            for k in 0..targets.n_dofs() {
                targets.mu[(r.step, k)] = mu[k];
                targets.sigma[(r.step, k)] = sigma[k];
            }
        }
    }
}

/// Whether some step ended `Infeasible` in both passes (`(step, worst shortfall)` lists) with
/// its shortfall not below [`STALL_SHARE`] of the previous one.
fn stalled(previous: &[(usize, f64)], now: &[(usize, f64)]) -> bool {
    now.iter().any(|&(t, short)| {
        previous
            .iter()
            .any(|&(tp, prev)| tp == t && short > STALL_SHARE * prev)
    })
}

/// max_j (α_j − F_j) (non-finite F counts as 0).
fn worst_probabilities_shortfall(probabilities: &[f64], alpha: &[f64]) -> f64 {
    probabilities
        .iter()
        .zip(alpha)
        .map(|(f, a)| a - if f.is_finite() { *f } else { 0.0 })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// No harm ([`LeftShortOptions::no_harm`]): whether a step result must not be a refit target,
/// because it ended `Infeasible` further from its constraints (worst shortfall) than it started.
/// On Table 4 such results put joint ranges at F ≈ 0 (the optimiser traded a repeller's
/// shortfall of ≈ 0.2 for a range's 0.95); as targets they moved the refitted ProMP there, and
/// the next pass started that step at a dead end.
pub fn no_harm(r: &StepReport) -> bool {
    r.status == StepStatus::Infeasible
        && worst_probabilities_shortfall(&r.probabilities, &r.alpha)
            > worst_probabilities_shortfall(&r.initial_probabilities, &r.alpha)
}

/// The step options of a step that ended `Infeasible` in the last `k` passes: 2^k times the
/// evaluation budget and the line-search budget ([`LeftShortOptions::escalations`]); `k` = 0
/// gives `step` itself.
pub fn escalated_budget(step: &super::StepOptions, k: usize) -> super::StepOptions {
    let factor = 1usize << k.min(16);
    super::StepOptions {
        max_evaluations: step.max_evaluations.saturating_mul(factor),
        line_search_evaluations: step.line_search_evaluations.saturating_mul(factor),
        ..step.clone()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constraints::Evaluation;
    use crate::constraints::cdf::{normal_cdf, normal_pdf};
    use crate::optimize::lbfgs::LbfgsStatus;
    use nalgebra::{DMatrix, DVector};

    /// F = Φ((b − μ)/σ) ≥ α on one dof (an upper bound).
    struct UpperBound(f64);

    impl ConstraintSet for UpperBound {
        fn n_dofs(&self) -> usize {
            1
        }
        fn n_constraints(&self) -> usize {
            1
        }
        fn label(&self, _j: usize) -> String {
            "upper bound".into()
        }
        fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
            out.reset(1, 1, with_gradient);
            let z = (self.0 - mu[0]) / sigma[0];
            out.probabilities[0] = normal_cdf(z);
            if with_gradient {
                out.grad_mu[0] = -normal_pdf(z) / sigma[0];
                out.grad_log_sigma[0] = -normal_pdf(z) * z;
            }
        }
    }

    /// One step under [`UpperBound`]; the "refit" reaches `reach` of the change to its targets
    /// (the robot's refit reaches about half of one step's change).
    struct Toy {
        set: UpperBound,
        alpha: Vec<f64>,
        reach: f64,
    }

    impl PassProblem for Toy {
        type Model = Marginals;
        fn n_steps(&self) -> usize {
            1
        }
        fn begin_pass(&mut self, _initial: &Marginals) {}
        fn set(&self, _t: usize) -> (&dyn ConstraintSet, &[f64]) {
            (&self.set, &self.alpha)
        }
        fn refit(
            &self,
            model: &Marginals,
            targets: &Marginals,
        ) -> Result<(Marginals, RefitResult)> {
            let r = self.reach;
            let mu = &model.mu + (&targets.mu - &model.mu) * r;
            let sigma = model
                .sigma
                .zip_map(&targets.sigma, |a, b| a * (b / a).powf(r));
            let fit = RefitResult {
                w_mean: DVector::zeros(0),
                w_cov: DMatrix::zeros(0, 0),
                w_cov_factor: DMatrix::zeros(0, 0),
                mean_residual_max: 0.0,
                mean_residual_rms: 0.0,
                sigma_residual_max: 0.0,
                sigma_residual_rel_max: 0.0,
                sigma_residual_rel_max_reachable: 0.0,
                targets_raised: 0,
                iterations: 0,
                status: LbfgsStatus::Converged,
                covariance_objective: 0.0,
            };
            Ok((Marginals::new(mu, sigma)?, fit))
        }
        fn marginals(&self, model: &Marginals) -> Option<Marginals> {
            Some(model.clone())
        }
        fn stop_on_repeated_infeasible(&self) -> bool {
            true
        }
    }

    fn run_toy(rules: LeftShortOptions, max_evaluations: usize) -> PassesOutcome<Marginals> {
        run_toy_with(rules, max_evaluations, 0.5, -2.0)
    }

    fn run_toy_with(
        rules: LeftShortOptions,
        max_evaluations: usize,
        reach: f64,
        bound: f64,
    ) -> PassesOutcome<Marginals> {
        let prior = Marginals::new(
            DMatrix::from_element(1, 1, 0.0),
            DMatrix::from_element(1, 1, 1.0),
        )
        .unwrap();
        let mut toy = Toy {
            set: UpperBound(bound),
            alpha: vec![0.95],
            reach,
        };
        let mut opts = Algorithm1Options::default();
        opts.step.max_evaluations = max_evaluations;
        opts.robot_left_short = rules;
        run_passes(
            &mut toy,
            prior.clone(),
            prior,
            &opts,
            &PassOptions::default(),
        )
        .unwrap()
    }

    #[test]
    fn an_escalated_budget_solves_a_step_the_old_stall_rule_gave_up_on() {
        // F = Φ(−2) = 0.023 at the prior; a budget of 2 evaluations per step leaves the step
        // short in every pass by more than half as much as before (the half-reaching refit gives
        // part of it back), so the old rule stops after two passes.
        let old = run_toy(LeftShortOptions::off(), 2);
        assert_eq!(old.stop, PassStop::Infeasible);
        assert_eq!(old.steps_per_pass.len(), 2);
        let new = run_toy(LeftShortOptions::default(), 2);
        assert_eq!(new.stop, PassStop::NoViolation, "{:?}", new.steps_per_pass);
        let (mu, sigma) = (new.model.mu[(0, 0)], new.model.sigma[(0, 0)]);
        assert!(normal_cdf((-2.0 - mu) / sigma) >= 0.95 - redetect_slack(1e-4, 0.95));
        // The later passes ran with an escalated budget.
        assert!(new.reports.iter().skip(1).any(|r| r.evaluations > 2));
    }

    #[test]
    fn a_result_further_from_its_constraints_than_its_start_is_no_target() {
        let report = |status, start: f64, end: f64| StepReport {
            step: 0,
            status,
            outer_iterations: 1,
            rounds_taken_back: 0,
            inner_iterations: 1,
            evaluations: 1,
            labels: vec!["a".into(), "b".into()],
            alpha: vec![0.95, 0.95],
            initial_probabilities: vec![start, 0.96],
            probabilities: vec![0.96, end],
            lambda: vec![1.0, 1.0],
            kl: 1.0,
            duality_gap: 0.0,
            mu: vec![5.0],
            sigma: vec![0.1],
        };
        // Started 0.2 short on `a`, ended 0.95 short on `b` (a range at F = 0): harm.
        assert!(no_harm(&report(StepStatus::Infeasible, 0.75, 0.0)));
        // Closer than it started, or feasible: a target.
        assert!(!no_harm(&report(StepStatus::Infeasible, 0.75, 0.9)));
        assert!(!no_harm(&report(StepStatus::Converged, 0.75, 0.0)));
        let prior = Marginals::new(
            DMatrix::from_element(1, 1, 0.0),
            DMatrix::from_element(1, 1, 1.0),
        )
        .unwrap();
        let left = LeftShort::new(LeftShortOptions::default(), &prior);
        let mut targets = prior.clone();
        targets.mu[(0, 0)] = 5.0;
        left.end_pass(
            &mut targets,
            &prior,
            &[report(StepStatus::Infeasible, 0.75, 0.0)],
        );
        assert_eq!(targets, prior);
        let off = LeftShort::new(LeftShortOptions::off(), &prior);
        targets.mu[(0, 0)] = 5.0;
        off.end_pass(
            &mut targets,
            &prior,
            &[report(StepStatus::Infeasible, 0.75, 0.0)],
        );
        assert!((targets.mu[(0, 0)] - 5.0).abs() < 1e-12);
    }

    #[test]
    fn the_escalated_budget_doubles_per_pass_left_short() {
        let step = crate::optimize::StepOptions::default();
        assert_eq!(
            escalated_budget(&step, 0).max_evaluations,
            step.max_evaluations
        );
        let twice = escalated_budget(&step, 2);
        assert_eq!(twice.max_evaluations, 4 * step.max_evaluations);
        assert_eq!(
            twice.line_search_evaluations,
            4 * step.line_search_evaluations
        );
        assert_eq!(twice.max_outer, step.max_outer);
    }

    #[test]
    fn a_repeated_infeasible_step_stalls_unless_its_shortfall_halves() {
        // The structural case of Table 4: F = 0 against α = 0.95 in both passes.
        assert!(stalled(&[(0, 0.95)], &[(0, 0.95)]));
        // A step that gets closer (9e-2 -> 2e-2) goes on, and so does one only infeasible once.
        assert!(!stalled(&[(14, 0.087)], &[(14, 0.017)]));
        assert!(!stalled(&[(14, 0.087)], &[(15, 0.087)]));
        assert!(!stalled(&[], &[(3, 0.5)]));
        // Just above half the previous shortfall is no progress.
        assert!(stalled(&[(2, 0.1), (5, 0.2)], &[(5, 0.11)]));
    }
}
