//! The unscented transform's weights, the square root of a step's marginal that spreads its
//! sigma points (with the backward rule of each), and the constraint value g from the UT
//! moments (E, V): Gaussian for walls, Gamma for repellers and waypoints (module table of
//! [`super`]).
//!
//! | scheme | λ_ut | square root S (Σ = S Sᵀ) |
//! |---|---|---|
//! | [`UtScheme::Textbook`] | α²(n + κ) − n | Cholesky factor |
//! | [`UtScheme::OfficialCode`] | (α² + κ)·n | symmetric root Σ^½ (`tf.linalg.sqrtm`) |

use super::{UtKind, UtScheme};
use nalgebra::{DMatrix, DVector};
use tcpromp::constraints::cdf::{normal_cdf, normal_pdf};
use tcpromp::optimize::task_space::constraints::gamma_p_with_derivatives;

/// UT weights and spread for dimension `n` and κ.
#[derive(Debug, Clone, Copy)]
pub(super) struct UtWeights {
    /// √(n + λ)
    pub(super) spread: f64,
    pub(super) wm0: f64,
    pub(super) wc0: f64,
    pub(super) wi: f64,
}

impl UtWeights {
    pub(super) fn new(n: usize, alpha: f64, beta: f64, kappa: f64, scheme: UtScheme) -> Self {
        let n = n as f64;
        let lambda = match scheme {
            UtScheme::Textbook => alpha * alpha * (n + kappa) - n,
            UtScheme::OfficialCode => (alpha * alpha + kappa) * n,
        };
        let c = n + lambda;
        Self {
            spread: c.sqrt(),
            wm0: lambda / c,
            wc0: lambda / c + 1.0 - alpha * alpha + beta,
            wi: 1.0 / (2.0 * c),
        }
    }
}

/// The square root S of a step's marginal Σ whose columns spread the sigma points, and what
/// its backward rule needs.
pub(super) struct MarginalRoot {
    /// S with Σ = S Sᵀ.
    pub(super) s: DMatrix<f64>,
    /// For the symmetric root: Σ's eigenvectors Q and the roots √λ_i of its eigenvalues.
    eigen: Option<(DMatrix<f64>, DVector<f64>)>,
}

impl MarginalRoot {
    /// S of `sigma` by `scheme`; None when Σ is not positive definite.
    pub(super) fn new(sigma: &DMatrix<f64>, scheme: UtScheme) -> Option<Self> {
        match scheme {
            UtScheme::Textbook => Some(Self {
                s: sigma.clone().cholesky()?.l(),
                eigen: None,
            }),
            UtScheme::OfficialCode => {
                let e = sigma.clone().symmetric_eigen();
                if !e.eigenvalues.iter().all(|v| v.is_finite() && *v > 0.0) {
                    return None;
                }
                let r = e.eigenvalues.map(f64::sqrt);
                let q = e.eigenvectors;
                let s = &q * DMatrix::from_diagonal(&r) * q.transpose();
                Some(Self {
                    s,
                    eigen: Some((q, r)),
                })
            }
        }
    }

    /// Σ̄ = ∂loss/∂Σ from S̄ = ∂loss/∂S (not yet symmetrised). Cholesky: Murray 2016,
    /// Σ̄ = S⁻ᵀ Φ(Sᵀ S̄) S⁻¹ with Φ the lower triangle and half diagonal. Symmetric root:
    /// S dS + dS S = dΣ gives, in Σ's eigenbasis, Σ̄ = Q [(Qᵀ S̄ Q)_ij / (√λ_i + √λ_j)] Qᵀ.
    pub(super) fn backward(&self, d_s: &DMatrix<f64>) -> DMatrix<f64> {
        let d = self.s.nrows();
        match &self.eigen {
            None => {
                let mut p = self.s.transpose() * d_s;
                for i in 0..d {
                    for j in (i + 1)..d {
                        p[(i, j)] = 0.0;
                    }
                    p[(i, i)] *= 0.5;
                }
                let s_inv = self
                    .s
                    .clone()
                    .solve_lower_triangular(&DMatrix::identity(d, d))
                    .unwrap_or_else(|| DMatrix::zeros(d, d));
                s_inv.transpose() * p * &s_inv
            }
            Some((q, r)) => {
                let mut b = q.transpose() * d_s * q;
                for i in 0..d {
                    for j in 0..d {
                        b[(i, j)] /= r[i] + r[j];
                    }
                }
                q * b * q.transpose()
            }
        }
    }
}

/// g and (∂g/∂E, ∂g/∂V) from the UT moments.
pub(super) fn g_of_moments(kind: UtKind, alpha_c: f64, e: f64, v: f64) -> (f64, f64, f64) {
    const DEGENERATE: f64 = 1e-300;
    match kind {
        UtKind::Wall => {
            if v <= DEGENERATE {
                return (f64::from(u8::from(e > 0.0)) - alpha_c, 0.0, 0.0);
            }
            let sd = v.sqrt();
            let z = e / sd;
            let p = normal_pdf(z);
            (normal_cdf(z) - alpha_c, p / sd, -p * z / (2.0 * v))
        }
        UtKind::Repeller { radius_sq }
        | UtKind::Waypoint {
            tolerance_sq: radius_sq,
        } => {
            let sign = if matches!(kind, UtKind::Repeller { .. }) {
                1.0
            } else {
                -1.0
            };
            let offset = if sign > 0.0 { 0.0 } else { 1.0 };
            if v <= DEGENERATE || e <= 0.0 {
                let cdf = f64::from(u8::from(e <= radius_sq));
                return (offset + sign * cdf - alpha_c, 0.0, 0.0);
            }
            let shape = e * e / v;
            let rate = e / v;
            let (p, dp_da, dp_dx) = gamma_p_with_derivatives(shape, rate * radius_sq);
            let de = dp_da * 2.0 * e / v + dp_dx * radius_sq / v;
            let dv = dp_da * (-e * e / (v * v)) + dp_dx * (-e * radius_sq / (v * v));
            (offset + sign * p - alpha_c, sign * de, sign * dv)
        }
    }
}
