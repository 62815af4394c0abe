//! Chance constraints at one step, with moment matching (paper §2.2, method.md §5).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | μ_t | `mu` | per-joint mean at one step (rad), length `n_dofs` |
//! | σ_t | `sigma` | per-joint standard deviation at one step (rad), length `n_dofs` |
//! | θ | (`mu`, `log_sigma`) | the optimised parameters of one step |
//! | F_j(θ) | `probabilities[j]` | probability that constraint j holds |
//! | α | `alpha` | required confidence, 0.95 |
//!
//! Modules: [`cdf`] (Normal and Gamma CDFs with derivatives), [`moment`] (the corner and
//! sigma-point sets, E and V and their gradients), [`kinds`] (joint range, waypoint, wall,
//! repeller probabilities), [`step`] ([`StepConstraints`], the [`ConstraintSet`] of one step),
//! [`task`] (constraints of a whole task, feature steps, the Monte-Carlo check),
//! [`sphere_clearance`] (a small exact clearance model), [`prec`] (named tolerances).

pub mod cdf;
pub mod kinds;
pub mod moment;
pub mod prec;
pub mod sphere_clearance;
pub mod step;
pub mod task;

pub use kinds::{JointRange, Repellers, VirtualWall, Waypoint};
pub use moment::{MomentPoints, MomentSet};
pub use step::StepConstraints;
pub use task::{
    JointRangeMode, StepProbabilities, StepWaypoint, TaskConstraints, evaluate_steps, monte_carlo,
    monte_carlo_reports,
};

/// Probabilities and gradients of every constraint of a [`ConstraintSet`] at one θ.
///
/// Gradients are row-major, `n_constraints × n_dofs`: row j holds ∂F_j/∂μ_k (resp. ∂F_j/∂log σ_k).
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// F_j(θ) for every constraint j.
    pub probabilities: Vec<f64>,
    /// ∂F_j/∂μ_k, row-major `n_constraints × n_dofs`; empty when gradients were not asked for.
    pub grad_mu: Vec<f64>,
    /// ∂F_j/∂log σ_k, row-major `n_constraints × n_dofs`; empty when gradients were not asked for.
    pub grad_log_sigma: Vec<f64>,
    /// Log form, optional: ln F_j of every constraint, for sets that can evaluate it where F_j
    /// underflows (empty when the set does not provide it; then ln F_j = ln(`probabilities[j]`)).
    pub log_probabilities: Vec<f64>,
    /// Log form, optional: ∂ln F_j/∂μ_k, row-major like `grad_mu`; finite and useful where
    /// F_j and ∂F_j underflow. Empty when not provided (then ∂F_j/F_j is used).
    pub log_grad_mu: Vec<f64>,
    /// Log form, optional: ∂ln F_j/∂log σ_k, as `log_grad_mu`.
    pub log_grad_log_sigma: Vec<f64>,
}

impl Evaluation {
    /// Resizes the buffers for `n_constraints × n_dofs` (gradients only when `with_gradient`),
    /// filling them with zeros.
    pub fn reset(&mut self, n_constraints: usize, n_dofs: usize, with_gradient: bool) {
        self.probabilities.clear();
        self.probabilities.resize(n_constraints, 0.0);
        let g = if with_gradient {
            n_constraints * n_dofs
        } else {
            0
        };
        self.grad_mu.clear();
        self.grad_mu.resize(g, 0.0);
        self.grad_log_sigma.clear();
        self.grad_log_sigma.resize(g, 0.0);
        self.log_probabilities.clear();
        self.log_grad_mu.clear();
        self.log_grad_log_sigma.clear();
    }

    /// Sizes the optional log-form buffers (ln F_j = `probabilities`' logarithm, log-form
    /// gradients zero) for a set that fills them.
    pub fn enable_log_form(&mut self) {
        let m = self.probabilities.len();
        self.log_probabilities.clear();
        self.log_probabilities.resize(m, 0.0);
        let g = self.grad_mu.len();
        self.log_grad_mu.clear();
        self.log_grad_mu.resize(g, 0.0);
        self.log_grad_log_sigma.clear();
        self.log_grad_log_sigma.resize(g, 0.0);
    }
}

/// All chance constraints that act on one step, evaluated together so that they can share work
/// (the moment-matching set's forward kinematics is computed once for all of them).
///
/// This is the seam between the constraints and Algorithm 1: the optimiser sees only this trait.
pub trait ConstraintSet: Sync {
    /// Number of joints (length of μ and σ).
    fn n_dofs(&self) -> usize;
    /// Number of constraints.
    fn n_constraints(&self) -> usize;
    /// A short human-readable label of constraint `j` ("joint_range q3", "repeller link5/obstacle0").
    fn label(&self, j: usize) -> String;
    /// Evaluates F_j(μ, σ) of every constraint, and the gradients when `with_gradient`.
    /// Must never produce NaN: degenerate variance gives probability 1 or 0 with zero gradient.
    fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation);
}
