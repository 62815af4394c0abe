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
//!    with every constraint met.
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
use super::lbfgs::{self, LbfgsMemory, LbfgsOptions, LbfgsStatus, Objective};
use crate::constraints::cdf::normal_pdf;
use crate::constraints::{ConstraintSet, Evaluation};
use statrs::function::erf::erfc_inv;
use std::cell::RefCell;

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

/// The last constraint evaluation of a [`Lagrangian`], reused when θ comes back (the evaluation
/// does not depend on λ, so a new round starts without re-evaluating).
#[derive(Default)]
struct Cache {
    theta: Vec<f64>,
    sigma: Vec<f64>,
    eval: Evaluation,
    valid: bool,
    evaluations: usize,
}

/// The Lagrangian L(θ, λ) of one step as an [`Objective`] over θ = (μ, log σ).
pub struct Lagrangian<'a> {
    set: &'a dyn ConstraintSet,
    mu0: &'a [f64],
    sigma0: &'a [f64],
    alpha: &'a [f64],
    lambda: Vec<f64>,
    cache: RefCell<Cache>,
}

impl<'a> Lagrangian<'a> {
    /// The Lagrangian of `set` around the prior (`mu0`, `sigma0`) with multipliers `lambda`.
    ///
    /// # Panics
    /// When the lengths disagree with `set.n_dofs()` / `set.n_constraints()` (callers validate).
    pub fn new(
        set: &'a dyn ConstraintSet,
        mu0: &'a [f64],
        sigma0: &'a [f64],
        alpha: &'a [f64],
        lambda: &[f64],
    ) -> Self {
        assert_eq!(mu0.len(), set.n_dofs());
        assert_eq!(sigma0.len(), set.n_dofs());
        assert_eq!(alpha.len(), set.n_constraints());
        assert_eq!(lambda.len(), set.n_constraints());
        Self {
            set,
            mu0,
            sigma0,
            alpha,
            lambda: lambda.to_vec(),
            cache: RefCell::new(Cache::default()),
        }
    }

    /// Σ_k KL of θ to the prior.
    pub fn kl(&self, theta: &[f64]) -> f64 {
        let n = self.set.n_dofs();
        (0..n)
            .map(|k| kl_univariate(theta[k], theta[n + k].exp(), self.mu0[k], self.sigma0[k]))
            .sum()
    }

    /// The multipliers.
    pub fn lambda(&self) -> &[f64] {
        &self.lambda
    }

    /// Replaces the multipliers (the cached constraint evaluation stays valid).
    ///
    /// # Panics
    /// When the length differs from the number of constraints.
    pub fn set_lambda(&mut self, lambda: &[f64]) {
        self.lambda.copy_from_slice(lambda);
    }

    /// Constraint-set evaluations done so far (cache hits not counted).
    pub fn evaluations(&self) -> usize {
        self.cache.borrow().evaluations
    }

    /// Runs `f` on the constraint evaluation (with gradients) at θ, evaluating only when θ differs
    /// from the last point.
    pub fn with_evaluation<R>(&self, theta: &[f64], f: impl FnOnce(&Evaluation) -> R) -> R {
        self.ensure(theta);
        f(&self.cache.borrow().eval)
    }

    fn ensure(&self, theta: &[f64]) {
        let mut cache = self.cache.borrow_mut();
        let c = &mut *cache;
        if c.valid && c.theta.as_slice() == theta {
            return;
        }
        let n = self.set.n_dofs();
        c.theta.clear();
        c.theta.extend_from_slice(theta);
        c.sigma.clear();
        c.sigma.extend(theta[n..].iter().map(|s| s.exp()));
        self.set.evaluate(&theta[..n], &c.sigma, true, &mut c.eval);
        c.valid = true;
        c.evaluations += 1;
    }
}

impl Objective for Lagrangian<'_> {
    fn dim(&self) -> usize {
        2 * self.set.n_dofs()
    }

    fn value_and_gradient(&self, theta: &[f64], grad: &mut [f64]) -> f64 {
        let n = self.set.n_dofs();
        self.ensure(theta);
        let cache = self.cache.borrow();
        let (sigma, eval) = (&cache.sigma, &cache.eval);
        let mu = &theta[..n];
        let mut value = 0.0;
        for k in 0..n {
            value += kl_univariate(mu[k], sigma[k], self.mu0[k], self.sigma0[k]);
            let (gm, gs) = kl_univariate_gradient(mu[k], sigma[k], self.mu0[k], self.sigma0[k]);
            grad[k] = gm;
            grad[n + k] = gs;
        }
        let mut row = vec![0.0; 2 * n];
        for (j, (&l, &a)) in self.lambda.iter().zip(self.alpha).enumerate() {
            let (shortfall, _) = term_row(eval, j, n, a, &mut row);
            value += l * shortfall;
            for (g, r) in grad.iter_mut().zip(&row) {
                *g -= l * r;
            }
        }
        value
    }
}

/// Below this F_j the constraint term of the Lagrangian switches to its log form (module
/// header, "Log form"); the robot's constraint sets assemble their gradients in log form below
/// the same F₀ ([`crate::constraints::kinds::LOG_FORM_BELOW`]).
pub const LOG_FORM_BELOW: f64 = crate::constraints::kinds::LOG_FORM_BELOW;

/// The constraint term h_j with λ_j·h_j in L, and its θ-gradient −∇h_j written into `row`
/// (length 2n: μ then log σ). Returns (h_j, the value whose shortfall the dual step closes:
/// F_j, or F₀·ln F_j in the log form).
///
/// Above F₀ = [`LOG_FORM_BELOW`] h_j = α_j − F_j, the paper's term. Below it
/// h_j = α_j − F₀ − F₀·(ln F_j − ln F₀): C¹ at F₀, the same minimisers wherever an optimum meets
/// its constraint (F_j ≥ α_j > F₀), and a gradient F₀·∇ln F_j that stays finite and useful
/// where F_j and ∇F_j underflow (ln F_j and its gradient from the set's log form). A set
/// without log form keeps the paper's term everywhere.
fn term_row(eval: &Evaluation, j: usize, n: usize, alpha: f64, row: &mut [f64]) -> (f64, bool) {
    let p = eval.probabilities[j];
    let has_log = !eval.log_probabilities.is_empty();
    let has_log_grad = !eval.log_grad_mu.is_empty();
    let lp = if has_log {
        eval.log_probabilities[j]
    } else {
        p.ln()
    };
    // Only sets that provide the log form with its own gradient use it (the task-space and the
    // robot's sets): ∇F/F alone cannot rescue an underflowed step (∇F underflows with F).
    if p >= LOG_FORM_BELOW || !lp.is_finite() || !has_log_grad {
        if !eval.grad_mu.is_empty() {
            row[..n].copy_from_slice(&eval.grad_mu[j * n..(j + 1) * n]);
            row[n..].copy_from_slice(&eval.grad_log_sigma[j * n..(j + 1) * n]);
        }
        return (alpha - p, false);
    }
    let f0 = LOG_FORM_BELOW;
    if !eval.grad_mu.is_empty() {
        for k in 0..n {
            row[k] = f0 * eval.log_grad_mu[j * n + k];
            row[n + k] = f0 * eval.log_grad_log_sigma[j * n + k];
        }
    }
    (alpha - f0 - f0 * (lp - f0.ln()), true)
}

/// Probabilities F_j at (μ, σ), without gradients.
pub fn probabilities(set: &dyn ConstraintSet, mu: &[f64], sigma: &[f64]) -> Vec<f64> {
    let mut e = Evaluation::default();
    set.evaluate(mu, sigma, false, &mut e);
    e.probabilities
}

/// A DualNewton round that met every constraint, kept to take back a later step.
struct FeasibleRound {
    theta: Vec<f64>,
    probs: Vec<f64>,
    memory: LbfgsMemory,
    lambda: Vec<f64>,
}

/// Below this ‖D^½ g_j‖₂ a constraint has no gradient: its multiplier does not move θ.
const NO_GRADIENT: f64 = 1e-9;
/// Sweeps of projected Gauss–Seidel on the dual model.
const QP_SWEEPS: usize = 200;

/// The shortfall α − F linearised on the probit scale: φ(z)·(Φ⁻¹(α) − z), z = Φ⁻¹(F). A step
/// ΔF = φ(z)·Δz that closes it makes z, not F, move linearly, which matches how tail
/// probabilities respond (F = Φ(z) with z ≈ linear in θ for a Gaussian margin). Falls back to
/// α − F where Φ⁻¹ is not finite.
fn probit_residual(alpha: f64, p: f64) -> f64 {
    let probit = |q: f64| -std::f64::consts::SQRT_2 * erfc_inv(2.0 * q);
    if p > 1e-300 && p < 1.0 - 1e-15 {
        let z = probit(p);
        let r = normal_pdf(z) * (probit(alpha) - z);
        if r.is_finite() {
            return r;
        }
    }
    alpha - p
}

/// The dual Newton target λ' ≥ `floor` that maximises (α − F)ᵀΔ − ½ ΔᵀSΔ, Δ = λ' − λ, over the
/// constraints in `free` (others keep λ). `s` is row-major `m × m`.
fn dual_newton_target(
    s: &[f64],
    residual: &[f64],
    lambda: &[f64],
    free: &[bool],
    floor: f64,
) -> Vec<f64> {
    let m = lambda.len();
    let max_diag = (0..m)
        .filter(|&j| free[j])
        .fold(0.0f64, |acc, j| acc.max(s[j * m + j]));
    let ridge = 1e-10 * max_diag;
    let mut delta = vec![0.0; m];
    for _ in 0..QP_SWEEPS {
        let mut change = 0.0f64;
        for j in (0..m).filter(|&j| free[j]) {
            let sd: f64 = (0..m).map(|i| s[j * m + i] * delta[i]).sum();
            let d_jj = s[j * m + j] + ridge;
            let new = (delta[j] + (residual[j] - sd) / d_jj).max(floor - lambda[j]);
            change = change.max((new - delta[j]).abs() / (lambda[j] + new).abs().max(floor));
            delta[j] = new;
        }
        if change <= 1e-12 {
            break;
        }
    }
    lambda.iter().zip(&delta).map(|(l, d)| l + d).collect()
}

/// Runs Optimisation 1 at one step with the schedule of `opts` (module header): rounds of L-BFGS on
/// L(·, λ) followed by λ_j ← λ_j · exp(η_j (α_j − F_j(θ))), until the stopping test holds, a
/// constraint proves hopeless, or the rounds or evaluations run out. Always returns (bounded work,
/// never panics on well-sized input).
///
/// # Panics
/// When the slice lengths disagree with the constraint set (the caller validates them).
pub fn optimize_step(
    step: usize,
    set: &dyn ConstraintSet,
    mu0: &[f64],
    sigma0: &[f64],
    alpha: &[f64],
    opts: &StepOptions,
) -> StepReport {
    let n = set.n_dofs();
    let m = set.n_constraints();
    let newton = opts.schedule == Schedule::DualNewton;
    let mut theta: Vec<f64> = mu0
        .iter()
        .copied()
        .chain(sigma0.iter().map(|s| s.ln()))
        .collect();
    // D = (∇²KL at the prior)⁻¹ = diag(σ⁰², ½).
    let inv_diag: Vec<f64> = sigma0
        .iter()
        .map(|s| s * s)
        .chain(std::iter::repeat_n(0.5, n))
        .collect();
    let mut lag = Lagrangian::new(set, mu0, sigma0, alpha, &vec![opts.lambda0; m]);
    let fresh_memory = || {
        if opts.precondition {
            LbfgsMemory::preconditioned(inv_diag.clone())
        } else {
            LbfgsMemory::default()
        }
    };
    let mut memory = fresh_memory();
    let theta0 = theta.clone();
    let eta: Vec<f64> = alpha
        .iter()
        .map(|a| {
            if opts.eta_per_allowance {
                opts.eta * (1.0 - super::ALPHA) / (1.0 - a).max(1e-12)
            } else {
                opts.eta
            }
        })
        .collect();
    let feasible = |p: &[f64]| {
        p.iter()
            .zip(alpha)
            .all(|(p, a)| *p >= a - opts.feasibility_tol)
    };
    // The rows g_j (θ-gradients), their D^½-norms, and S = G H⁻¹ Gᵀ at the cached evaluation.
    let sensitivity = |eval: &Evaluation, memory: Option<&LbfgsMemory>| {
        let mut g = vec![0.0; m * 2 * n];
        // The shortfall each dual step should close: on the probit scale, or F₀·(ln α − ln F)
        // for a term in its log form (the row is then F₀·∇ln F).
        let mut targets = vec![0.0; m];
        for j in 0..m {
            let (_, log) = term_row(eval, j, n, alpha[j], &mut g[j * 2 * n..(j + 1) * 2 * n]);
            let p = eval.probabilities[j];
            targets[j] = if log {
                let lp = if eval.log_probabilities.is_empty() {
                    p.ln()
                } else {
                    eval.log_probabilities[j]
                };
                LOG_FORM_BELOW * (alpha[j].ln() - lp)
            } else {
                probit_residual(alpha[j], p)
            };
        }
        let norms: Vec<f64> = (0..m)
            .map(|j| {
                g[j * 2 * n..(j + 1) * 2 * n]
                    .iter()
                    .zip(&inv_diag)
                    .map(|(gi, hi)| gi * gi * hi)
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let mut hg = vec![0.0; m * 2 * n];
        for j in (0..m).filter(|&j| norms[j] > NO_GRADIENT) {
            let (row, out) = (
                &g[j * 2 * n..(j + 1) * 2 * n],
                &mut hg[j * 2 * n..(j + 1) * 2 * n],
            );
            match memory {
                Some(mem) if !mem.is_empty() => mem.apply_inverse(row, out),
                _ => out
                    .iter_mut()
                    .zip(row.iter().zip(&inv_diag))
                    .for_each(|(o, (r, h))| *o = r * h),
            }
        }
        let mut s = vec![0.0; m * m];
        for i in (0..m).filter(|&i| norms[i] > NO_GRADIENT) {
            for j in (0..m).filter(|&j| norms[j] > NO_GRADIENT) {
                let gi = &g[i * 2 * n..(i + 1) * 2 * n];
                let hj = &hg[j * 2 * n..(j + 1) * 2 * n];
                s[i * m + j] = gi.iter().zip(hj).map(|(a, b)| a * b).sum();
            }
        }
        // Symmetrise (the L-BFGS model is symmetric up to rounding).
        for i in 0..m {
            for j in 0..i {
                let v = 0.5 * (s[i * m + j] + s[j * m + i]);
                s[i * m + j] = v;
                s[j * m + i] = v;
            }
        }
        (norms, s, targets)
    };
    // The next multipliers of the DualNewton schedule, and the violated constraints that have no
    // gradient.
    let newton_update =
        |lambda: &[f64], probs: &[f64], norms: &[f64], s: &[f64], target: &[f64], limit: bool| {
            let residual: Vec<f64> = alpha.iter().zip(probs).map(|(a, p)| a - p).collect();
            let free: Vec<bool> = norms.iter().map(|g| *g > NO_GRADIENT).collect();
            let mut next = dual_newton_target(s, target, lambda, &free, opts.lambda_floor);
            let mut stuck = false;
            for j in 0..m {
                if free[j] {
                    // A decrease that moves ∇_θ L by more than `settle_tol` (it changes θ) is
                    // limited; one that does not (a constraint that no longer acts) is not.
                    let moves = (lambda[j] - next[j]) * norms[j] > opts.settle_tol;
                    if limit && moves {
                        next[j] = next[j].max(lambda[j] / opts.max_ratio);
                    }
                    if limit {
                        next[j] = next[j].min((lambda[j] * opts.max_ratio).max(opts.lambda0));
                    }
                } else if residual[j] > opts.feasibility_tol {
                    stuck = true;
                    next[j] = lambda[j] * (eta[j] * residual[j]).exp();
                } else {
                    next[j] = opts.lambda_floor;
                }
            }
            (next, stuck)
        };

    let (initial, initial_start) = lag.with_evaluation(&theta, |e| {
        let p = e.probabilities.clone();
        let start = (newton && opts.lambda0_from_prior).then(|| sensitivity(e, None));
        (p, start)
    });
    let mut probs = initial.clone();
    let prior_estimate = initial_start.is_some();
    let prior_has_gradient: Vec<bool> = initial_start
        .as_ref()
        .map_or(vec![true; m], |(norms, _, _)| {
            norms.iter().map(|g| *g > NO_GRADIENT).collect()
        });
    let mut rounds_taken_back = 0;
    if let Some((norms, s, targets)) = initial_start {
        let zero = vec![opts.lambda_floor; m];
        let (l0, _) = newton_update(&zero, &probs, &norms, &s, &targets, false);
        lag.set_lambda(&l0);
    }
    // The last round that met every constraint (θ, its probabilities, its L-BFGS memory, and
    // its λ): a DualNewton step that throws the solution far out of feasibility from there is
    // taken back and halved in log λ.
    let mut last_feasible: Option<FeasibleRound> = None;
    let mut taken_back: Option<Vec<f64>> = None;
    let mut inner_iterations = 0;
    let mut status = StepStatus::MaxIters;
    let mut outer = 0;
    let mut kl_prev = 0.0;
    let mut numerical_failure = initial.iter().any(|p| !p.is_finite());
    let mut stop_infeasible = false;
    while !numerical_failure && outer < opts.max_outer {
        let left = opts.max_evaluations.saturating_sub(lag.evaluations());
        if left == 0 {
            break;
        }
        outer += 1;
        let inner_opts = LbfgsOptions {
            // A strong-Wolfe search takes at least one evaluation per iteration.
            max_iters: opts.lbfgs.max_iters.min(left),
            ..opts.lbfgs.clone()
        };
        let res = match opts.inner_solver {
            InnerSolver::Own => lbfgs::minimize_warm(&lag, &theta, &inner_opts, &mut memory),
            InnerSolver::Argmin => lbfgs::minimize_argmin(&lag, &theta, &inner_opts),
        };
        inner_iterations += res.iterations;
        taken_back = None;
        if !(res.value.is_finite() && res.x.iter().all(|v| v.is_finite())) {
            if res.status == LbfgsStatus::LineSearchFailed && outer == 1 {
                numerical_failure = true;
            }
            break;
        }
        let moved = theta
            .iter()
            .zip(&res.x)
            .fold(0.0f64, |acc, (a, b)| acc.max((a - b).abs()));
        theta = res.x;
        let lambda = lag.lambda().to_vec();
        let next = if newton {
            let mem = (opts.inner_solver == InnerSolver::Own).then_some(&memory);
            let (norms, s, targets, p) = lag.with_evaluation(&theta, |e| {
                let (norms, s, targets) = sensitivity(e, mem);
                (norms, s, targets, e.probabilities.clone())
            });
            probs = p;
            let violation = alpha
                .iter()
                .zip(&probs)
                .fold(0.0f64, |v, (a, p)| v.max((a - p) / (1.0 - a)));
            // The start estimate is a linearisation at the prior; when the first round left a
            // constraint that was violated there with more than half its shortfall, start over
            // from the prior with the paper's λ⁰.
            if outer == 1 && prior_estimate {
                let poor = (0..m).any(|j| {
                    let r0 = alpha[j] - initial[j];
                    prior_has_gradient[j]
                        && r0 > opts.feasibility_tol
                        && alpha[j] - probs[j] > 0.5 * r0
                });
                if poor {
                    rounds_taken_back += 1;
                    theta.clone_from(&theta0);
                    probs.clone_from(&initial);
                    memory = fresh_memory();
                    lag.set_lambda(&vec![opts.lambda0; m]);
                    continue;
                }
            }
            if violation > opts.backtrack_violation {
                if let Some(FeasibleRound {
                    theta: theta_f,
                    probs: probs_f,
                    memory: memory_f,
                    lambda: lambda_f,
                }) = &last_feasible
                {
                    // Back to the feasible round, half the step in log λ.
                    let half: Vec<f64> = lambda_f
                        .iter()
                        .zip(&lambda)
                        .map(|(a, b)| (a * b).sqrt())
                        .collect();
                    theta.clone_from(theta_f);
                    probs.clone_from(probs_f);
                    memory = memory_f.clone();
                    lag.set_lambda(&half);
                    taken_back = Some(lambda_f.clone());
                    rounds_taken_back += 1;
                    continue;
                }
            }
            if feasible(&probs) {
                last_feasible = Some(FeasibleRound {
                    theta: theta.clone(),
                    probs: probs.clone(),
                    memory: memory.clone(),
                    lambda: lambda.clone(),
                });
            }
            let (next, stuck) = newton_update(&lambda, &probs, &norms, &s, &targets, true);
            let settle: f64 = (0..m).map(|j| (next[j] - lambda[j]).abs() * norms[j]).sum();
            let inner_done = res.status != LbfgsStatus::MaxIters;
            if feasible(&probs) && inner_done && settle <= opts.settle_tol {
                status = StepStatus::Converged;
                break;
            }
            if stuck {
                stop_infeasible = true;
                break;
            }
            next
        } else {
            probs = lag.with_evaluation(&theta, |e| e.probabilities.clone());
            let kl_now = lag.kl(&theta);
            let settled =
                moved <= opts.theta_tol || (kl_now - kl_prev).abs() <= opts.kl_rel_tol * kl_now;
            kl_prev = kl_now;
            if feasible(&probs) && settled && outer > 1 {
                status = StepStatus::Converged;
                break;
            }
            lambda
                .iter()
                .zip(alpha.iter().zip(&probs).zip(&eta))
                .map(|(l, ((a, p), e))| l * (e * (a - p)).exp())
                .collect()
        };
        if next.iter().any(|l| *l > opts.lambda_max) || outer == opts.max_outer {
            // The report keeps the multipliers of the last inner solve.
            if next.iter().any(|l| *l > opts.lambda_max) {
                stop_infeasible = !feasible(&probs);
            }
            break;
        }
        lag.set_lambda(&next);
    }
    if numerical_failure {
        status = StepStatus::NumericalFailure;
    } else if status != StepStatus::Converged {
        status = if feasible(&probs) && !stop_infeasible {
            StepStatus::MaxIters
        } else {
            StepStatus::Infeasible
        };
    }
    // After a step taken back, θ is that of the feasible round, and so are its multipliers.
    let lambda = taken_back.unwrap_or_else(|| lag.lambda().to_vec());
    let sigma: Vec<f64> = theta[n..].iter().map(|s| s.exp()).collect();
    let kl = lag.kl(&theta);
    let duality_gap = lambda
        .iter()
        .zip(probs.iter().zip(alpha))
        .map(|(l, (p, a))| l * (p - a))
        .sum();
    StepReport {
        step,
        status,
        duality_gap,
        outer_iterations: outer,
        rounds_taken_back,
        inner_iterations,
        evaluations: lag.evaluations(),
        labels: (0..m).map(|j| set.label(j)).collect(),
        alpha: alpha.to_vec(),
        initial_probabilities: initial,
        probabilities: probs,
        lambda,
        kl,
        mu: theta[..n].to_vec(),
        sigma,
    }
}
