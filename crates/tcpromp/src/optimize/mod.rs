//! Algorithm 1: per-step KL optimisation under chance constraints, and the refit of the weight
//! distribution (paper §2.3, method.md §6).
//!
//! Optimisation 1 ([`optimize_marginals`]) finds the feature steps (those where some F_j < α at
//! the initial marginals) and optimises each of them independently, in parallel, with
//! [`step::optimize_step`]; every other step keeps its initial marginals. Optimisation 2
//! ([`refit::refit`]) turns the optimised marginals back into a weight distribution.
//!
//! Two multiplier schedules exist ([`step`] module header): the default
//! ([`StepOptions::default`], [`Schedule::DualNewton`]) and the paper's loop read literally
//! ([`StepOptions::paper`]: λ⁰ = 100, η = 1, 5 L-BFGS iterations per round, 100 rounds).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | t | `step` | time step, 0..`n_steps` |
//! | μ_t⁰, σ_t⁰ | `Marginals` rows | initial per-step means and standard deviations |
//! | μ_t*, σ_t* | [`MarginalsResult::marginals`] | optimised ones |
//! | F_{k,t} | `StepReport::probabilities` | constraint probabilities |
//! | α | `alpha` | confidence, 0.95 |
//! | t_feature | [`MarginalsResult::feature_steps`] | steps where some F < α initially |
//!
//! [`verify`] is the sampling verification every result ends with: the moment-matched
//! feasibility of Optimisation 1 is an estimate (`estimated_all_feasible`), the verdict is the
//! Monte-Carlo check of the final ProMP.

pub mod kl;
pub mod lbfgs;
pub mod passes;
pub mod promp;
pub mod refit;
pub mod robot;
pub mod step;
pub mod task_space;
pub mod verify;

pub use step::{InnerSolver, Schedule, StepOptions, StepReport, StepStatus, optimize_step};

use crate::constraints::ConstraintSet;
use crate::{Error, Result};
use nalgebra::DMatrix;
use rayon::prelude::*;

/// The paper's confidence α for every constraint.
pub const ALPHA: f64 = 0.95;

/// Per-step Gaussian marginals, `n_steps × n_dofs` (rows are time).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Marginals {
    /// Means μ_t (rad, or m for task-space problems).
    pub mu: DMatrix<f64>,
    /// Standard deviations σ_t (same unit), all > 0.
    pub sigma: DMatrix<f64>,
}

impl Marginals {
    /// Validated marginals.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] when the shapes differ, [`Error::NotFinite`] for NaN/∞,
    /// [`Error::InvalidInput`] for a standard deviation ≤ 0.
    pub fn new(mu: DMatrix<f64>, sigma: DMatrix<f64>) -> Result<Self> {
        if mu.shape() != sigma.shape() {
            return Err(Error::DimensionMismatch {
                what: "sigma (n_steps × n_dofs)".into(),
                expected: mu.len(),
                found: sigma.len(),
            });
        }
        crate::error::ensure_finite("mu", mu.as_slice())?;
        crate::error::ensure_finite("sigma", sigma.as_slice())?;
        if let Some(i) = sigma.iter().position(|s| *s <= 0.0) {
            return Err(Error::invalid(
                "sigma",
                format!(
                    "standard deviation at step {}, dof {} is {} but must be > 0",
                    i % sigma.nrows(),
                    i / sigma.nrows(),
                    sigma[i]
                ),
            ));
        }
        Ok(Self { mu, sigma })
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.mu.nrows()
    }

    /// Number of degrees of freedom.
    pub fn n_dofs(&self) -> usize {
        self.mu.ncols()
    }

    /// μ_t as a vector.
    pub fn mu_at(&self, t: usize) -> Vec<f64> {
        self.mu.row(t).iter().copied().collect()
    }

    /// σ_t as a vector.
    pub fn sigma_at(&self, t: usize) -> Vec<f64> {
        self.sigma.row(t).iter().copied().collect()
    }
}

/// The constraints of one step with their required confidences.
pub struct StepConstraints<'a> {
    /// The chance constraints acting at the step.
    pub set: &'a dyn ConstraintSet,
    /// α_j for each constraint of `set`.
    pub alpha: Vec<f64>,
}

impl<'a> StepConstraints<'a> {
    /// Every constraint of `set` with the same confidence `alpha`.
    pub fn uniform(set: &'a dyn ConstraintSet, alpha: f64) -> Self {
        Self {
            alpha: vec![alpha; set.n_constraints()],
            set,
        }
    }
}

/// Settings of Optimisation 1.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Algorithm1Options {
    /// Settings of each step's two loops.
    pub step: StepOptions,
    /// Run the steps one after another instead of with rayon (for timing one core).
    pub sequential: bool,
    /// Re-detection passes of the robot path ([`robot::optimize_promp`], [`passes`]); the
    /// task-space problems carry their own (`TaskSpaceProblem::redetect_rounds`) and
    /// [`optimize_marginals`] is always the single pass.
    #[serde(default)]
    pub redetect: passes::PassOptions,
    /// Bound on the evaluations of one line search on the robot path ([`robot::optimize_promp`]:
    /// it replaces `step.line_search_evaluations` there), [`ROBOT_LINE_SEARCH_EVALUATIONS`] by
    /// default. The task-space problems use `step.line_search_evaluations`.
    #[serde(default = "robot_line_search_evaluations")]
    pub robot_line_search_evaluations: usize,
    /// Bound on each step's evaluations on the robot path ([`robot::optimize_promp`]: it
    /// replaces `step.max_evaluations` there), [`ROBOT_MAX_EVALUATIONS`] by default.
    #[serde(default = "robot_max_evaluations")]
    pub robot_max_evaluations: usize,
    /// The inner L-BFGS gradient tolerance on the robot path ([`robot::optimize_promp`]: it
    /// replaces `step.lbfgs.grad_tol` there), [`ROBOT_GRAD_TOL`] by default.
    #[serde(default = "robot_grad_tol")]
    pub robot_grad_tol: f64,
    /// [`StepOptions::budget_lookahead`] on the robot path ([`robot::optimize_promp`]), on by
    /// default ([`ROBOT_BUDGET_LOOKAHEAD`]).
    #[serde(default = "robot_budget_lookahead")]
    pub robot_budget_lookahead: bool,
    /// The robot path's rules for a step that Optimisation 1 leaves short
    /// ([`passes::LeftShortOptions`]: no-harm targets, budget escalation).
    #[serde(default)]
    pub robot_left_short: passes::LeftShortOptions,
    /// The verified robot path's target margin and sampling rounds
    /// ([`robot::VerifiedTargets`], [`robot::optimize_promp_with`] only).
    #[serde(default)]
    pub robot_verified: robot::VerifiedTargets,
}

/// Default of [`Algorithm1Options::robot_grad_tol`] (the task space keeps `step.lbfgs.grad_tol`
/// = 1e-6). On 32 of Table 4's problems (seed 7, 8 per scenario) 1e-4 took 15 % fewer
/// evaluations and 7 % fewer passes than 1e-6 at the same verdicts and range kept; 1e-5 saved
/// 11 %; 1e-3 lost 9 of the 30 verified problems (BENCHMARKS.md, session 9 `t4opt1`).
pub const ROBOT_GRAD_TOL: f64 = 1e-4;

fn robot_grad_tol() -> f64 {
    ROBOT_GRAD_TOL
}

/// Default of [`Algorithm1Options::robot_budget_lookahead`].
pub const ROBOT_BUDGET_LOOKAHEAD: bool = true;

fn robot_budget_lookahead() -> bool {
    ROBOT_BUDGET_LOOKAHEAD
}

/// Default of [`Algorithm1Options::robot_max_evaluations`]. On Table 4 (120 problems) a third of
/// Optimisation 1's evaluations went to first-pass steps that ran the 200-evaluation budget out,
/// most with every constraint met but λ not settled; the re-detection passes take such steps up
/// again from the refitted ProMP. With 100: 26 % fewer evaluations (1530 → 1135 per problem),
/// 7.04 passes instead of 7.64, 117 instead of 116 problems verified, range kept 0.892 (0.893)
/// (BENCHMARKS.md, session 8 section).
pub const ROBOT_MAX_EVALUATIONS: usize = 100;

fn robot_max_evaluations() -> usize {
    ROBOT_MAX_EVALUATIONS
}

/// Default of [`Algorithm1Options::robot_line_search_evaluations`]. The robot's capsule
/// repellers are nonsmooth (a pair's closest points jump between features). On Table 4's
/// `single` c0 with the strong-Wolfe budget of 80, 80 % of Optimisation 1's line searches took one
/// evaluation and 91 % at most three, while the 7 % that took 8–81 (zooming into a kink: 19 of
/// those 42 ended with a step below 10⁻⁶ or none) made 79 % of the line searches' evaluations.
/// Over all 120 Table 4 problems a budget of 8 cut Optimisation 1's evaluations by 9 % at the
/// same 116 sampling verdicts and a range kept of 0.893 (0.892 before); 4 cut them by 19 % but
/// two more problems failed their verification (BENCHMARKS.md, session 8 section).
pub const ROBOT_LINE_SEARCH_EVALUATIONS: usize = 8;

fn robot_line_search_evaluations() -> usize {
    ROBOT_LINE_SEARCH_EVALUATIONS
}

impl Default for Algorithm1Options {
    /// [`StepOptions::default`], in parallel, the default passes,
    /// [`ROBOT_LINE_SEARCH_EVALUATIONS`] and [`ROBOT_MAX_EVALUATIONS`] on the robot path.
    fn default() -> Self {
        Self {
            step: StepOptions::default(),
            sequential: false,
            redetect: passes::PassOptions::default(),
            robot_line_search_evaluations: ROBOT_LINE_SEARCH_EVALUATIONS,
            robot_max_evaluations: ROBOT_MAX_EVALUATIONS,
            robot_grad_tol: ROBOT_GRAD_TOL,
            robot_budget_lookahead: ROBOT_BUDGET_LOOKAHEAD,
            robot_left_short: passes::LeftShortOptions::default(),
            robot_verified: robot::VerifiedTargets::default(),
        }
    }
}

/// The outcome of Optimisation 1 over all steps.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct MarginalsResult {
    /// μ_t*, σ_t* at every step (non-feature steps unchanged).
    pub marginals: Marginals,
    /// Steps where some F_j < α_j at the initial marginals, ascending.
    pub feature_steps: Vec<usize>,
    /// One report per feature step, in the order of `feature_steps` ([`optimize_marginals`]);
    /// with re-detection passes ([`robot::optimize_promp`]) the reports of every pass, pass by
    /// pass, so a step optimised in two passes has two.
    pub reports: Vec<StepReport>,
}

impl MarginalsResult {
    /// An estimate, not a check: true when no feature step ended `Infeasible` or
    /// `NumericalFailure`, judged by the moment-matched probabilities of Optimisation 1 at the
    /// optimised marginals (before the refit). A success needs the sampling verification of the
    /// final ProMP ([`verify`]).
    ///
    /// With re-detection passes a step can have several reports; only its last one counts.
    pub fn estimated_all_feasible(&self) -> bool {
        self.reports.iter().enumerate().all(|(i, r)| {
            self.reports[i + 1..]
                .iter()
                .any(|later| later.step == r.step)
                || matches!(r.status, StepStatus::Converged | StepStatus::MaxIters)
        })
    }

    /// Optimised parameters the paper's way: 2·`n_dofs` (μ and σ) per step optimisation (per
    /// feature step in a single pass; a step re-optimised in a later pass counts again).
    pub fn optimized_parameters(&self) -> usize {
        2 * self.marginals.n_dofs() * self.reports.len()
    }
}

fn validate(marginals: &Marginals, sets: &[StepConstraints<'_>]) -> Result<()> {
    if sets.len() != marginals.n_steps() {
        return Err(Error::DimensionMismatch {
            what: "constraint sets (one per step)".into(),
            expected: marginals.n_steps(),
            found: sets.len(),
        });
    }
    for (t, s) in sets.iter().enumerate() {
        if s.set.n_dofs() != marginals.n_dofs() {
            return Err(Error::DimensionMismatch {
                what: format!("constraint set n_dofs at step {t}"),
                expected: marginals.n_dofs(),
                found: s.set.n_dofs(),
            });
        }
        if s.alpha.len() != s.set.n_constraints() {
            return Err(Error::DimensionMismatch {
                what: format!("alpha at step {t}"),
                expected: s.set.n_constraints(),
                found: s.alpha.len(),
            });
        }
        if let Some(a) = s.alpha.iter().find(|a| !(**a > 0.0 && **a < 1.0)) {
            return Err(Error::invalid(
                format!("alpha at step {t}"),
                format!("{a} is not a probability in (0, 1)"),
            ));
        }
    }
    Ok(())
}

/// Feature steps: those where some F_j(μ_t⁰, σ_t⁰) < α_j (paper §3.1, method.md §6).
///
/// # Errors
/// As [`optimize_marginals`].
pub fn feature_steps(marginals: &Marginals, sets: &[StepConstraints<'_>]) -> Result<Vec<usize>> {
    validate(marginals, sets)?;
    let is_feature = |t: usize| {
        let p = step::probabilities(sets[t].set, &marginals.mu_at(t), &marginals.sigma_at(t));
        p.iter()
            .zip(&sets[t].alpha)
            .any(|(p, a)| p < a || !p.is_finite())
    };
    Ok((0..marginals.n_steps())
        .into_par_iter()
        .filter(|&t| is_feature(t))
        .collect())
}

/// Optimisation 1 of Algorithm 1: optimises every feature step independently (in parallel), and
/// keeps the initial marginals elsewhere.
///
/// # Errors
/// [`Error::DimensionMismatch`] when the number of constraint sets differs from `n_steps`, or a
/// set's `n_dofs` or α length does not fit; [`Error::InvalidInput`] for α outside (0, 1).
/// A step that cannot meet its constraints is *not* an error: its report says `Infeasible`.
pub fn optimize_marginals(
    marginals: &Marginals,
    sets: &[StepConstraints<'_>],
    opts: &Algorithm1Options,
) -> Result<MarginalsResult> {
    let features = feature_steps(marginals, sets)?;
    let run = |&t: &usize| {
        optimize_step(
            t,
            sets[t].set,
            &marginals.mu_at(t),
            &marginals.sigma_at(t),
            &sets[t].alpha,
            &opts.step,
        )
    };
    let reports: Vec<StepReport> = if opts.sequential {
        features.iter().map(run).collect()
    } else {
        features.par_iter().map(run).collect()
    };
    let mut out = marginals.clone();
    for r in &reports {
        for k in 0..marginals.n_dofs() {
            out.mu[(r.step, k)] = r.mu[k];
            out.sigma[(r.step, k)] = r.sigma[k];
        }
    }
    Ok(MarginalsResult {
        marginals: out,
        feature_steps: features,
        reports,
    })
}
