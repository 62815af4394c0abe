//! Test fixtures shared by the unit tests and the integration tests (compiled for tests and the
//! `oracle` feature only, never in a release build of the library).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | x_0 ≤ b | [`AxisWall::bound`] | a wall on the first coordinate of a 2-D task space |
//! | α_c | 0.05 | its largest allowed violation probability |
//! | (m⁰, V⁰) | [`rising_prior`] | a 2-D prior whose x_0 rises from 0 to 1, variance 0.04 per weight |
//! | Ψ | [`WallProblem::basis`] | the basis, `n_steps × n_basis` |

use super::{CpProblem, UtConstraints, UtKind};
use nalgebra::{DMatrix, DVector};

/// x_0 ≤ `bound` in a 2-D task space with identity kinematics, α_c = 5 %.
#[derive(Debug, Clone, Copy)]
pub struct AxisWall {
    /// The wall's position on the first coordinate.
    pub bound: f64,
}

impl UtConstraints for AxisWall {
    fn dim(&self) -> usize {
        2
    }
    fn n_constraints(&self) -> usize {
        1
    }
    fn kind(&self, _j: usize) -> UtKind {
        UtKind::Wall
    }
    fn alpha_c(&self, _j: usize) -> f64 {
        0.05
    }
    fn label(&self, _j: usize) -> String {
        "wall x0".into()
    }
    fn value(&self, _j: usize, x: &[f64], grad: &mut [f64]) -> f64 {
        grad[0] = 1.0;
        grad[1] = 0.0;
        x[0] - self.bound
    }
}

/// A prior over `2 n_basis` weights (x_0's first): x_0's weights rise from 0 to 1, x_1's are 0,
/// each with variance 0.04 and no correlation.
pub fn rising_prior(n_basis: usize) -> (DVector<f64>, DMatrix<f64>) {
    let mean = DVector::from_fn(2 * n_basis, |i, _| {
        if i < n_basis {
            i as f64 / (n_basis - 1) as f64
        } else {
            0.0
        }
    });
    (mean, DMatrix::identity(2 * n_basis, 2 * n_basis) * 0.04)
}

/// The wall x_0 ≤ `wall.bound` at every step of `basis`, for the [`rising_prior`] over
/// `basis`'s weights, without observation noise: what a [`CpProblem`] borrows.
#[derive(Debug, Clone)]
pub struct WallProblem {
    /// Ψ, `n_steps × n_basis`.
    pub basis: DMatrix<f64>,
    /// m⁰ of the [`rising_prior`].
    pub w_mean0: DVector<f64>,
    /// V⁰ of the [`rising_prior`].
    pub w_cov0: DMatrix<f64>,
    /// The wall of every step.
    pub wall: AxisWall,
}

impl WallProblem {
    /// The wall at `bound` on every step of `basis`.
    pub fn new(basis: DMatrix<f64>, bound: f64) -> Self {
        let (w_mean0, w_cov0) = rising_prior(basis.ncols());
        WallProblem {
            basis,
            w_mean0,
            w_cov0,
            wall: AxisWall { bound },
        }
    }

    /// The problem, borrowing these parts.
    pub fn problem(&self) -> CpProblem<'_> {
        CpProblem {
            basis: &self.basis,
            w_mean0: &self.w_mean0,
            w_cov0: &self.w_cov0,
            noise_var: &[0.0, 0.0],
            steps: vec![&self.wall as &dyn UtConstraints; self.basis.nrows()],
        }
    }
}
