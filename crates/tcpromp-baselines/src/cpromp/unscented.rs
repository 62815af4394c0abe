//! The unscented transform's weights and the constraint value g from its moments (E, V):
//! Gaussian for walls, Gamma for repellers and waypoints (module table of [`super`]).

use super::UtKind;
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
    pub(super) fn new(n: usize, alpha: f64, beta: f64, kappa: f64) -> Self {
        let n = n as f64;
        let c = alpha * alpha * (n + kappa);
        let lambda = c - n;
        Self {
            spread: c.sqrt(),
            wm0: lambda / c,
            wc0: lambda / c + 1.0 - alpha * alpha + beta,
            wi: 1.0 / (2.0 * c),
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
