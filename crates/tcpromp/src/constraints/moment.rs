//! Moment matching over a deterministic point set (paper Eq. (3), method.md §5).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | S | [`MomentPoints`] | the points q_s = μ + σ ⊙ u_s with weights w_s |
//! | u_s | `offsets` | offset of point s in units of σ (row-major `n_points × n_dofs`) |
//! | E\[c\], V\[c\] | [`moments`] | Σ w_s c(q_s), Σ w_s (c(q_s) − E)² |
//!
//! Gradients from ∇_q c at the points: ∂q_s,k/∂μ_k = 1 and ∂q_s,k/∂log σ_k = u_s,k σ_k, so
//! ∂E/∂θ = Σ w_s ∇c_s · ∂q_s/∂θ and ∂V/∂θ = 2 Σ w_s (c_s − E) ∇c_s · ∂q_s/∂θ
//! (the −2E ∂E term of ∂(E\[c²\] − E²) cancels against Σ w_s = 1).

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// The largest number of joints the corner set accepts (2^16 = 65 536 points).
pub const MAX_CORNER_DOFS: usize = 16;

/// Which deterministic point set moment matching uses.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum MomentSet {
    /// All 2^D corners q_k ∈ {μ_k − 2σ_k, μ_k + 2σ_k}, equal weights (the paper's Eq. (3)).
    /// For a linear map it overstates the variance 4× — the paper's conservatism.
    #[default]
    Corners,
    /// The 2D + 1 unscented sigma points μ and μ ± √(D+κ) σ_k e_k, with weights κ/(D+κ) and
    /// 1/(2(D+κ)); exact mean and variance for linear maps. κ ≥ 0 keeps every weight ≥ 0.
    SigmaPoints {
        /// The spread parameter κ ≥ 0.
        kappa: f64,
    },
}

/// Default κ of [`MomentSet::SigmaPoints`].
pub const DEFAULT_SIGMA_POINT_KAPPA: f64 = 1.0;

/// The points of a [`MomentSet`] for D joints.
#[derive(Debug, Clone, PartialEq)]
pub struct MomentPoints {
    /// Number of joints D.
    pub n_dofs: usize,
    /// u_s,k, row-major `n_points × n_dofs`: q_s,k = μ_k + u_s,k σ_k.
    pub offsets: Vec<f64>,
    /// w_s, summing to 1.
    pub weights: Vec<f64>,
}

impl MomentPoints {
    /// Number of points.
    pub fn n_points(&self) -> usize {
        self.weights.len()
    }

    /// Offsets u_s of point s (length D).
    pub fn offset(&self, s: usize) -> &[f64] {
        &self.offsets[s * self.n_dofs..(s + 1) * self.n_dofs]
    }

    /// m₂ = Σ_s w_s u_s,0², the set's second moment of the offsets (the same on every dof for
    /// both sets): V = m₂ · Var for a linear map (4 for the corners, 1 for the sigma points).
    pub fn offset_second_moment(&self) -> f64 {
        (0..self.n_points())
            .map(|s| self.weights[s] * self.offset(s)[0] * self.offset(s)[0])
            .sum()
    }

    /// Writes q_s = μ + σ ⊙ u_s into `q`.
    pub fn point_into(&self, s: usize, mu: &[f64], sigma: &[f64], q: &mut [f64]) {
        for (k, u) in self.offset(s).iter().enumerate() {
            q[k] = mu[k] + u * sigma[k];
        }
    }
}

impl MomentSet {
    /// Checks the parameters for `n_dofs` joints.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for no joints, more than [`MAX_CORNER_DOFS`] with the corner set,
    /// or a negative / non-finite κ.
    pub fn validate(&self, n_dofs: usize) -> Result<()> {
        if n_dofs == 0 {
            return Err(Error::invalid("moment set", "needs at least one joint"));
        }
        match *self {
            MomentSet::Corners if n_dofs > MAX_CORNER_DOFS => Err(Error::invalid(
                "moment set",
                format!(
                    "the corner set of {n_dofs} joints has 2^{n_dofs} points; use sigma points above {MAX_CORNER_DOFS} joints"
                ),
            )),
            MomentSet::SigmaPoints { kappa } if !(kappa >= 0.0 && kappa.is_finite()) => {
                Err(Error::invalid(
                    "sigma-point kappa",
                    format!("{kappa} must be finite and ≥ 0"),
                ))
            }
            _ => Ok(()),
        }
    }

    /// The points for `n_dofs` joints.
    ///
    /// # Errors
    /// As [`MomentSet::validate`].
    pub fn points(&self, n_dofs: usize) -> Result<MomentPoints> {
        self.validate(n_dofs)?;
        Ok(match *self {
            MomentSet::Corners => {
                let n = 1usize << n_dofs;
                let mut offsets = Vec::with_capacity(n * n_dofs);
                for s in 0..n {
                    for k in 0..n_dofs {
                        offsets.push(if (s >> k) & 1 == 1 { 2.0 } else { -2.0 });
                    }
                }
                MomentPoints {
                    n_dofs,
                    offsets,
                    weights: vec![1.0 / n as f64; n],
                }
            }
            MomentSet::SigmaPoints { kappa } => {
                let d = n_dofs as f64;
                let h = (d + kappa).sqrt();
                let mut offsets = vec![0.0; n_dofs];
                let mut weights = vec![kappa / (d + kappa)];
                for k in 0..n_dofs {
                    for sign in [1.0, -1.0] {
                        let mut u = vec![0.0; n_dofs];
                        u[k] = sign * h;
                        offsets.extend(u);
                        weights.push(0.5 / (d + kappa));
                    }
                }
                MomentPoints {
                    n_dofs,
                    offsets,
                    weights,
                }
            }
        })
    }
}

/// E = Σ w_s c_s and V = Σ w_s (c_s − E)² (two-pass, so V ≥ 0 and no cancellation).
pub fn moments(values: &[f64], weights: &[f64]) -> (f64, f64) {
    let e: f64 = values.iter().zip(weights).map(|(c, w)| w * c).sum();
    let v: f64 = values
        .iter()
        .zip(weights)
        .map(|(c, w)| w * (c - e) * (c - e))
        .sum();
    (e, v)
}

/// Gradients of E and V with respect to μ and log σ, from the values c_s and the gradients
/// ∇_q c at every point (`grads` row-major `n_points × n_dofs`).
///
/// Returns (∂E/∂μ, ∂E/∂log σ, ∂V/∂μ, ∂V/∂log σ), each of length D. This is the reference form;
/// the constraint evaluation fuses it with the CDF's chain rule.
pub fn moment_gradients(
    points: &MomentPoints,
    sigma: &[f64],
    values: &[f64],
    grads: &[f64],
) -> [Vec<f64>; 4] {
    let d = points.n_dofs;
    let (e, _) = moments(values, &points.weights);
    let mut out = [vec![0.0; d], vec![0.0; d], vec![0.0; d], vec![0.0; d]];
    for s in 0..points.n_points() {
        let w = points.weights[s];
        let dv = 2.0 * w * (values[s] - e);
        let u = points.offset(s);
        for k in 0..d {
            let g = grads[s * d + k];
            let ls = u[k] * sigma[k];
            out[0][k] += w * g;
            out[1][k] += w * g * ls;
            out[2][k] += dv * g;
            out[3][k] += dv * g * ls;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_set_overstates_linear_variance_four_times_and_sigma_points_are_exact() {
        let mu = [0.3, -0.2, 1.0];
        let sigma = [0.1, 0.2, 0.05];
        let a = [1.0, -2.0, 3.0];
        let exact_var: f64 = a.iter().zip(&sigma).map(|(a, s)| (a * s) * (a * s)).sum();
        let exact_mean: f64 = a.iter().zip(&mu).map(|(a, m)| a * m).sum();
        for (set, factor) in [
            (MomentSet::Corners, 4.0),
            (
                MomentSet::SigmaPoints {
                    kappa: DEFAULT_SIGMA_POINT_KAPPA,
                },
                1.0,
            ),
        ] {
            let p = set.points(3).unwrap();
            let mut q = [0.0; 3];
            let vals: Vec<f64> = (0..p.n_points())
                .map(|s| {
                    p.point_into(s, &mu, &sigma, &mut q);
                    a.iter().zip(&q).map(|(a, q)| a * q).sum()
                })
                .collect();
            let (e, v) = moments(&vals, &p.weights);
            assert!((e - exact_mean).abs() < 1e-12);
            assert!((v - factor * exact_var).abs() < 1e-12, "{set:?}: {v}");
            assert!((p.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        assert_eq!(MomentSet::Corners.points(7).unwrap().n_points(), 128);
        assert_eq!(
            MomentSet::SigmaPoints { kappa: 1.0 }
                .points(7)
                .unwrap()
                .n_points(),
            15
        );
        assert!(MomentSet::Corners.points(17).is_err());
        assert!(MomentSet::SigmaPoints { kappa: -1.0 }.points(3).is_err());
    }
}
