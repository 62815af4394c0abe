//! The Lagrangian of one feature step as an L-BFGS objective over θ = (μ, log σ), with the
//! log-form constraint term below F₀ (module header of [`super`], "Log form").
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | L(θ, λ) | [`Lagrangian`] | Σ_k KL(N(μ_k, σ_k) ‖ N(μ⁰_k, σ⁰_k)) + Σ_j λ_j (α_j − F_j(θ)) |
//! | F₀ | [`LOG_FORM_BELOW`] | below it the term uses ln F_j |
//! | F_j | [`probabilities`] | the constraint probabilities at (μ, σ) |

use super::*;

/// The last constraint evaluation of a [`Lagrangian`], reused when θ comes back (the evaluation
/// does not depend on λ, so a new round starts without re-evaluating). Its buffers move from
/// step to step with the [`super::StepWorkspace`].
#[derive(Default)]
pub(super) struct Cache {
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
        Self::in_parts(set, mu0, sigma0, alpha, lambda.to_vec(), Cache::default())
    }

    /// [`Lagrangian::new`] on the buffers `lambda` (the multipliers, moved in) and `cache` (its
    /// contents are discarded, its allocations reused).
    pub(super) fn in_parts(
        set: &'a dyn ConstraintSet,
        mu0: &'a [f64],
        sigma0: &'a [f64],
        alpha: &'a [f64],
        lambda: Vec<f64>,
        mut cache: Cache,
    ) -> Self {
        assert_eq!(mu0.len(), set.n_dofs());
        assert_eq!(sigma0.len(), set.n_dofs());
        assert_eq!(alpha.len(), set.n_constraints());
        assert_eq!(lambda.len(), set.n_constraints());
        cache.valid = false;
        cache.evaluations = 0;
        Self {
            set,
            mu0,
            sigma0,
            alpha,
            lambda,
            cache: RefCell::new(cache),
        }
    }

    /// The buffers back ([`Lagrangian::in_parts`]).
    pub(super) fn into_parts(self) -> (Vec<f64>, Cache) {
        (self.lambda, self.cache.into_inner())
    }

    /// Sets every multiplier to `value` (the cached constraint evaluation stays valid).
    pub(super) fn fill_lambda(&mut self, value: f64) {
        self.lambda.iter_mut().for_each(|l| *l = value);
    }

    /// The multipliers, to change in place (the cached constraint evaluation stays valid).
    pub(super) fn lambda_mut(&mut self) -> &mut [f64] {
        &mut self.lambda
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
        // grad −= λ_j·(row of `term_row`), the row's entries formed as `term_row` forms them
        // (zero when the set gives no gradient), so the bits are those of the row written out.
        for (j, (&l, &a)) in self.lambda.iter().zip(self.alpha).enumerate() {
            let (shortfall, mode) = term_mode(eval, j, a);
            value += l * shortfall;
            let (gm, gs) = grad.split_at_mut(n);
            if eval.grad_mu.is_empty() {
                grad.iter_mut().for_each(|g| *g -= l * 0.0);
                continue;
            }
            let (rm, rs) = match mode {
                TermMode::Plain => (&eval.grad_mu, &eval.grad_log_sigma),
                TermMode::Log => (&eval.log_grad_mu, &eval.log_grad_log_sigma),
            };
            let (rm, rs) = (&rm[j * n..(j + 1) * n], &rs[j * n..(j + 1) * n]);
            match mode {
                TermMode::Plain => {
                    gm.iter_mut().zip(rm).for_each(|(g, r)| *g -= l * r);
                    gs.iter_mut().zip(rs).for_each(|(g, r)| *g -= l * r);
                }
                TermMode::Log => {
                    let f0 = LOG_FORM_BELOW;
                    gm.iter_mut().zip(rm).for_each(|(g, r)| *g -= l * (f0 * r));
                    gs.iter_mut().zip(rs).for_each(|(g, r)| *g -= l * (f0 * r));
                }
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
pub(super) fn term_row(
    eval: &Evaluation,
    j: usize,
    n: usize,
    alpha: f64,
    row: &mut [f64],
) -> (f64, bool) {
    let (h, mode) = term_mode(eval, j, alpha);
    if !eval.grad_mu.is_empty() {
        match mode {
            TermMode::Plain => {
                row[..n].copy_from_slice(&eval.grad_mu[j * n..(j + 1) * n]);
                row[n..].copy_from_slice(&eval.grad_log_sigma[j * n..(j + 1) * n]);
            }
            TermMode::Log => {
                let f0 = LOG_FORM_BELOW;
                for k in 0..n {
                    row[k] = f0 * eval.log_grad_mu[j * n + k];
                    row[n + k] = f0 * eval.log_grad_log_sigma[j * n + k];
                }
            }
        }
    }
    (h, mode == TermMode::Log)
}

/// Which form constraint j's term takes ([`term_row`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TermMode {
    /// α_j − F_j, row ∇F_j.
    Plain,
    /// The log form, row F₀·∇ln F_j.
    Log,
}

/// The term h_j of [`term_row`] and its form, without the row.
fn term_mode(eval: &Evaluation, j: usize, alpha: f64) -> (f64, TermMode) {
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
        return (alpha - p, TermMode::Plain);
    }
    let f0 = LOG_FORM_BELOW;
    (alpha - f0 - f0 * (lp - f0.ln()), TermMode::Log)
}

/// Probabilities F_j at (μ, σ), without gradients.
pub fn probabilities(set: &dyn ConstraintSet, mu: &[f64], sigma: &[f64]) -> Vec<f64> {
    let mut e = Evaluation::default();
    set.evaluate(mu, sigma, false, &mut e);
    e.probabilities
}
