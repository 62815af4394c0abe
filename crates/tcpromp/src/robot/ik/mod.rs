//! Bounded Jacobian inverse kinematics of the tool (method.md §3): damped least squares with an
//! error-dependent Levenberg–Marquardt damping, joint bounds held by an active set, seeded random
//! restarts, and a trajectory IK that warm-starts every step from the previous solution.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q | `q` | joint positions (rad / m), length `n_dofs` |
//! | x* | [`IkTarget`] | target tool pose (or position) in the base frame |
//! | e | `err` | residual: position p* − p (m) and rotation vector log(R* Rᵀ) (rad), world frame |
//! | J | `cols` | geometric tool Jacobian, one 6-vector column per dof |
//! | λ | `lambda` | damping: λ = μ (½‖e‖² + λ_min) (Sugihara 2011, "Solvability-unconcerned IK") |
//! | [lo, hi] | `bounds` | per-dof band, inside the hardware limits |
//!
//! One step solves Δq = Jᵀ (J_F J_Fᵀ + λ I)⁻¹ e with a 6 × 6 (or 3 × 3) Cholesky, where J_F keeps
//! only the free dofs: a dof sitting on a bound whose step would leave the band is frozen for that
//! step. Steps that do not reduce ‖e‖ are rejected and μ grows. An attempt ends at the tolerances,
//! on a stall (five accepted steps in a row that barely reduce ‖e‖²), at the budget, or — with
//! [`IkOptions::held_stop`] — at the first step held by a bound that keeps most of the score far
//! from the target (the target is out of reach inside the band). Everything runs on buffers made
//! once in [`IkSolver::new`]: the iteration loop does not allocate.
//!
//! The report never hides a failure: `q` is always inside the bounds, the residuals are those of
//! FK(q) for the returned `q`, and anything that is not within the tolerances has a non-converged
//! [`IkStatus`].
//!
//! | module | what |
//! |---|---|
//! | `target` | the problem and its records: [`IkTarget`], [`IkOptions`], [`IkStatus`], [`IkReport`], [`TrajectoryIkReport`]; [`random_start`] |
//! | `solver` | [`IkSolver`]: the damped-least-squares iteration, restarts, trajectory IK; `Chain::ik` |

mod solver;
mod target;

pub use solver::IkSolver;
pub use target::{
    HELD_STOP_MIN_SCORE, IkOptions, IkReport, IkStatus, IkTarget, TrajectoryIkReport,
    UNIT_QUATERNION_TOLERANCE, random_start,
};
