//! Optimisation 1 at one feature step: the Lagrangian of paper Eq. (4), minimised by L-BFGS in
//! θ = (μ, log σ) (inner loop), with exponential multiplier updates (outer loop, paper §2.3).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | θ = (μ, s = log σ) | `theta` | parameters of one step, length 2·`n_dofs` |
//! | μ⁰, σ⁰ | `mu0`, `sigma0` | the initial marginals of the step |
//! | F_j(θ) | `probabilities[j]` | probability that constraint j holds |
//! | g_j = ∇_θ F_j | `grad_mu`, `grad_log_sigma` rows | its gradient |
//! | α_j | `alpha[j]` | required confidence of constraint j (0.95) |
//! | λ_j | `lambda[j]` | Lagrange multiplier (paper: λ⁰ = 100) |
//! | η, η_j | `eta`, `step` | step of the exponential method of multipliers (paper: 1) |
//! | L(θ, λ) | [`Lagrangian`] | Σ_k KL(N(μ_k, σ_k) ‖ N(μ⁰_k, σ⁰_k)) + Σ_j λ_j (α_j − F_j(θ)) |
//! | D | `inv_diag` | inverse of the KL Hessian at the prior: diag(σ⁰², ½) |
//! | H | `LbfgsMemory` | the L-BFGS model of ∇²_θ L (its inverse, started from D) |
//! | S = G H⁻¹ Gᵀ | `s` | sensitivity ∂F/∂λ of the inner minimiser θ(λ) |
//!
//! # Two schedules
//! Both run rounds of "minimise L(·, λ) over θ with L-BFGS, then λ_j ← λ_j · exp(η_j (α_j − F_j))"
//! and keep every multiplier positive. They differ in the step η_j, the start λ⁰, the inner budget
//! and the stopping test.
//!
//! [`Schedule::Paper`] ([`StepOptions::paper`]) is the paper's loop read literally: λ⁰ = 100 on
//! every constraint, η_j = η = 1, a fixed 5 L-BFGS iterations per round with the curvature pairs
//! kept between rounds, and "λ settles" read as "θ stopped moving" (max |Δθ| ≤ 1e-4 or relative
//! KL change ≤ 1e-3 between rounds), at most 100 rounds. Because λ⁰ = 100 lies far above the
//! multipliers of the KL scale (Σ KL per step ≈ 0.1–5) and α − F_j ≥ α − 1 = −0.05, a multiplier
//! can shrink by at most e^−0.05 per round: the primal over-satisfies its active constraints
//! (F ≈ 0.96–0.97 where 0.95 would do) until the rounds run out.
//!
//! [`Schedule::DualNewton`] (the default) keeps the multiplicative form and picks η_j per round:
//! 1. **Start.** At the prior θ⁰ the Lagrangian with λ = 0 is minimised and its Hessian is exactly
//!    D⁻¹, so S⁰ = G D Gᵀ is exact there. λ⁰ is the dual Newton step (step 3) from λ = 0:
//!    constraints met at the prior start at `lambda_floor` instead of at 100. When the first round
//!    leaves a constraint that was violated at the prior with more than half its shortfall (the
//!    linearisation at the prior was poor), the step starts over from the prior with the paper's
//!    λ⁰ = `lambda0` on every constraint.
//! 2. **Inner solve.** L-BFGS preconditioned by D (H⁰ = γ·D instead of γ·I: the μ-curvatures
//!    1/σ⁰² span many decades between joints) to the gradient tolerance ‖D^½ ∇L‖∞ ≤ `grad_tol`,
//!    with the curvature pairs kept between rounds; the first evaluation of a round is the last
//!    one of the previous round (the constraint evaluation does not depend on λ).
//! 3. **Multiplier step.** The target λ' maximises the quadratic model of the dual function
//!    q(λ') = rᵀ(λ' − λ) − ½ (λ' − λ)ᵀ S (λ' − λ) over λ' ≥ `lambda_floor` (projected
//!    Gauss–Seidel), S = G H⁻¹ Gᵀ with H⁻¹ from the L-BFGS memory, and the shortfall linearised on
//!    the probit scale, r_j = φ(z_j)(Φ⁻¹(α_j) − z_j) with z_j = Φ⁻¹(F_j) (tail probabilities
//!    respond linearly in z, not in F). The step is η_j = ln(λ'_j/λ_j)/(α_j − F_j): a
//!    multiplicative update whose step makes the linearised F_j(θ(λ')) reach α_j on the active
//!    constraints. Trust limits per round: λ'_j ≤ max(`max_ratio` · λ_j, `lambda0`), and
//!    λ'_j ≥ λ_j / `max_ratio` unless the decrease leaves ∇_θ L unchanged (within `settle_tol`);
//!    a constraint without gradient (F_j ≈ 1: its λ_j (α_j − F_j) is a constant of L) drops to
//!    the floor.
//! 4. **Take back.** A round that leaves some F_j short by more than `backtrack_violation` ·
//!    (1 − α_j), coming from a round that met every constraint, is discarded: θ and the L-BFGS
//!    memory return to that round's and λ to the geometric mean of the two rounds' λ (the inner
//!    solution jumped to another basin, as the 1 mm end waypoint of the segment problem does).
//! 5. **Stop.** Converged when the inner solve converged, every F_j ≥ α_j − `feasibility_tol`, and
//!    λ settles in the sense that the step would no longer move θ: Σ_j |λ'_j − λ_j| ‖D^½ g_j‖₂ ≤
//!    `settle_tol` (the change of ∇_θ L in the metric of the prior). This reading ignores the
//!    multipliers of inactive constraints whose gradient is zero, since their λ_j (F_j − α_j) is a
//!    constant of L. Infeasible when a violated constraint has no gradient at the end of a round
//!    (no local move raises it), when a multiplier passes `lambda_max`, or when the rounds or the
//!    evaluation budget `max_evaluations` run out with a violation; MaxIters when they run out
//!    with every constraint met, or (`budget_lookahead`, the robot path's default) after a round
//!    that met every constraint when fewer evaluations are left than that round used.
//!
//! # Log form
//! Where a constraint's F_j underflows its term α_j − F_j has no useful gradient (F ≈ 10⁻³⁰
//! has ∇F ≈ 10⁻²⁹, and below ≈ 10⁻³⁰⁸ both are 0): a dead end. For sets that evaluate ln F_j
//! and its gradient ([`Evaluation::log_probabilities`]; the task-space sets do), the term below
//! F₀ = [`LOG_FORM_BELOW`] is α_j − F₀ − F₀·(ln F_j − ln F₀) instead: C¹ at F₀, unchanged above
//! it (so every optimum that meets its constraint is the paper's), and with the finite gradient
//! F₀·∇ln F_j below. The dual step then uses the row F₀·∇ln F_j and the shortfall
//! F₀·(ln α_j − ln F_j). The robot's sets ([`crate::constraints::StepConstraints`]) provide it
//! too: ln Φ by continued fraction, ln P(k, y) in log space, the joint range as
//! Φ(a)(1 − Φ(b)/Φ(a)).
//!
//! Where DualNewton departs from the paper's literal loop: λ⁰ (an estimate instead of 100, with
//! the paper's 100 as the fallback), η_j (adaptive instead of 1), the inner budget (a gradient
//! tolerance instead of 5 iterations), the preconditioner, the trust limits and take-backs, an
//! evaluation budget, and the reading of "λ settles". The update itself stays
//! λ_j ← λ_j · exp(η_j (α_j − F_j)) with λ_j > 0.

use super::kl::{kl_univariate, kl_univariate_gradient};
use super::lbfgs::{self, LbfgsMemory, LbfgsOptions, LbfgsStatus, LbfgsWorkspace, Objective};
use crate::constraints::cdf::normal_pdf;
use crate::constraints::{ConstraintSet, Evaluation};
use statrs::function::erf::erfc_inv;
use std::cell::RefCell;

mod lagrangian;
mod rounds;
mod solve;

pub use lagrangian::{LOG_FORM_BELOW, Lagrangian, probabilities};
pub use rounds::StepWorkspace;
pub use solve::{StepProblem, optimize_step, optimize_step_in};

/// Which L-BFGS implementation runs the inner loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InnerSolver {
    /// This crate's L-BFGS with a fused value-and-gradient call ([`lbfgs::minimize`]).
    #[default]
    Own,
    /// argmin 0.11's `LBFGS` with the More–Thuente line search ([`lbfgs::minimize_argmin`]).
    /// It keeps no memory between rounds, so [`Schedule::DualNewton`] builds S from D alone.
    Argmin,
}

/// How the multipliers move between inner solves, and when a step counts as settled (module
/// header, "Two schedules").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// The paper's loop: λ_j ← λ_j · exp(η_j (α_j − F_j)) with the fixed η; settled when θ stops
    /// moving (`theta_tol`, `kl_rel_tol`).
    Paper,
    /// The same multiplicative update with the step η_j of a dual Newton step; settled when the
    /// step no longer moves θ (`settle_tol`).
    #[default]
    DualNewton,
}

/// Settings of Algorithm 1's two loops. [`StepOptions::default`] is the fast schedule,
/// [`StepOptions::paper`] the paper's.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct StepOptions {
    /// The multiplier schedule.
    pub schedule: Schedule,
    /// Initial multiplier λ⁰ of every constraint (paper: 100) unless `lambda0_from_prior`.
    pub lambda0: f64,
    /// Start from the dual Newton step at the prior (module header, DualNewton step 1) instead of
    /// `lambda0` (only with [`Schedule::DualNewton`]).
    pub lambda0_from_prior: bool,
    /// Multiplier step η of [`Schedule::Paper`] (paper: 1), also the growth step of a violated
    /// constraint without gradient.
    pub eta: f64,
    /// Per-constraint steps η_j = η · (1 − 0.95)/(1 − α_j) (the paper's η_k are per constraint):
    /// identical to η for the paper's α = 0.95, and proportionally larger for tighter
    /// confidences (α = 0.999 allows a 50× smaller violation, so the same relative shortfall
    /// moves the multiplier as much). Off: η for every constraint.
    pub eta_per_allowance: bool,
    /// Bound on outer rounds (multiplier updates).
    pub max_outer: usize,
    /// Bound on constraint-set evaluations of the step (the inner budget of a round is cut to
    /// what is left).
    pub max_evaluations: usize,
    /// A constraint counts as met when F_j ≥ α_j − `feasibility_tol`.
    pub feasibility_tol: f64,
    /// [`Schedule::Paper`]: the primal solution has settled when max_k |Δθ_k| ≤ `theta_tol`
    /// between rounds, or the KL changed by at most `kl_rel_tol` · KL.
    pub theta_tol: f64,
    /// See `theta_tol`.
    pub kl_rel_tol: f64,
    /// [`Schedule::DualNewton`]: λ has settled when Σ_j |Δλ_j| ‖D^½ g_j‖₂ ≤ `settle_tol`.
    pub settle_tol: f64,
    /// Smallest multiplier (the multiplicative update keeps λ > 0).
    pub lambda_floor: f64,
    /// [`Schedule::DualNewton`]: per round, a multiplier grows at most to
    /// max(`max_ratio` · λ_j, `lambda0`), and one whose constraint moves θ shrinks at most by
    /// `max_ratio`.
    pub max_ratio: f64,
    /// [`Schedule::DualNewton`]: a round after which some constraint misses its α_j by more than
    /// `backtrack_violation` · (1 − α_j), coming from a round that met every constraint, is taken
    /// back: θ returns to that round's and λ to the geometric mean of the two rounds' λ.
    pub backtrack_violation: f64,
    /// A multiplier above this bound means the constraint cannot be met: stop, `Infeasible`.
    pub lambda_max: f64,
    /// Precondition L-BFGS with D, the inverse KL Hessian at the prior.
    pub precondition: bool,
    /// The inner L-BFGS budgets and tolerances (per round).
    pub lbfgs: LbfgsOptions,
    /// Which L-BFGS implementation to use.
    pub inner_solver: InnerSolver,
    /// Bound on the evaluations of one line search of the own L-BFGS ([`InnerSolver::Own`],
    /// [`lbfgs::minimize_warm_with`]); [`lbfgs::LINE_SEARCH_EVALUATIONS`] by default. The robot
    /// path replaces it by [`crate::optimize::Algorithm1Options::robot_line_search_evaluations`].
    #[serde(default = "default_line_search_evaluations")]
    pub line_search_evaluations: usize,
    /// [`Schedule::DualNewton`]: stop (`MaxIters`) after a round that met every constraint when
    /// fewer evaluations are left than that round used: a further round would most likely be
    /// cut short by the budget, and its inner solve would not finish.
    #[serde(default)]
    pub budget_lookahead: bool,
}

fn default_line_search_evaluations() -> usize {
    lbfgs::LINE_SEARCH_EVALUATIONS
}

impl Default for StepOptions {
    /// The fast schedule, [`Schedule::DualNewton`].
    fn default() -> Self {
        Self {
            schedule: Schedule::DualNewton,
            lambda0: 100.0,
            lambda0_from_prior: true,
            eta: 1.0,
            eta_per_allowance: false,
            max_outer: 30,
            max_evaluations: 200,
            feasibility_tol: 1e-4,
            theta_tol: 1e-4,
            kl_rel_tol: 1e-3,
            settle_tol: 1e-4,
            lambda_floor: 1e-8,
            max_ratio: 10.0,
            backtrack_violation: 0.5,
            lambda_max: 1e8,
            precondition: true,
            lbfgs: LbfgsOptions {
                max_iters: 40,
                grad_tol: 1e-6,
                ..LbfgsOptions::default()
            },
            inner_solver: InnerSolver::Own,
            line_search_evaluations: lbfgs::LINE_SEARCH_EVALUATIONS,
            budget_lookahead: false,
        }
    }
}

impl StepOptions {
    /// The paper's schedule read literally (module header): λ⁰ = 100, η = 1, 5 L-BFGS
    /// iterations per round without preconditioner, θ-settling test, at most 100 rounds.
    pub fn paper() -> Self {
        Self {
            schedule: Schedule::Paper,
            lambda0: 100.0,
            lambda0_from_prior: false,
            eta: 1.0,
            eta_per_allowance: false,
            max_outer: 100,
            max_evaluations: usize::MAX,
            precondition: false,
            lbfgs: LbfgsOptions {
                max_iters: 5,
                ..LbfgsOptions::default()
            },
            ..Self::default()
        }
    }
}

/// How the optimisation of one step ended. Data, not an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum StepStatus {
    /// Every F_j ≥ α_j − tol and the stopping test of the schedule held.
    Converged,
    /// Every F_j ≥ α_j − tol at the end, but the stopping test did not hold when the rounds or
    /// the evaluations ran out.
    MaxIters,
    /// Some F_j < α_j − tol at the end: after the last round, when a multiplier exceeded its
    /// bound, or when a violated constraint had no gradient.
    Infeasible,
    /// The objective became non-finite at the start (a constraint set returned NaN).
    NumericalFailure,
}

/// Everything Algorithm 1 found out about one feature step.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct StepReport {
    /// Index of the step.
    pub step: usize,
    /// How it ended.
    pub status: StepStatus,
    /// Outer rounds done (inner solves).
    pub outer_iterations: usize,
    /// Rounds whose result was discarded ([`Schedule::DualNewton`]: a start estimate that left a
    /// constraint short, or a step taken back).
    pub rounds_taken_back: usize,
    /// L-BFGS iterations summed over all rounds.
    pub inner_iterations: usize,
    /// Constraint-set evaluations (with gradients, except none).
    pub evaluations: usize,
    /// Labels of the constraints, in order.
    pub labels: Vec<String>,
    /// Required confidence α_j of each constraint.
    pub alpha: Vec<f64>,
    /// F_j at the initial marginals.
    pub initial_probabilities: Vec<f64>,
    /// F_j at the optimised marginals.
    pub probabilities: Vec<f64>,
    /// The multipliers λ_j of the last inner solve (the one that produced μ*, σ*).
    pub lambda: Vec<f64>,
    /// Σ_k KL(N(μ_k, σ_k) ‖ N(μ⁰_k, σ⁰_k)) at the optimum.
    pub kl: f64,
    /// Σ_j λ_j (F_j − α_j): when every F_j ≥ α_j and θ minimises L(·, λ), the duality gap, an
    /// upper bound on KL − KL* (how much a longer multiplier schedule could still gain).
    pub duality_gap: f64,
    /// Optimised means μ* (length `n_dofs`).
    pub mu: Vec<f64>,
    /// Optimised standard deviations σ* (length `n_dofs`).
    pub sigma: Vec<f64>,
}

#[cfg(test)]
mod tests;
