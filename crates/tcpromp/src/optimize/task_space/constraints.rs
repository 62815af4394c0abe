//! Chance constraints of task-space problems (identity kinematics, any number of dimensions):
//! circular/spherical repellers, walls and waypoints, by moment matching over the corner set
//! {μ_k ± 2σ_k} exactly as the robot constraints do (paper Eq. (3), method.md §5).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | x | corner point | a member of the corner set S |
//! | d(x) = ‖x − c‖ − r | repeller clearance | signed distance to the obstacle surface |
//! | nᵀx − b | wall value | allowed side nᵀx ≤ b |
//! | ‖x − p‖² | waypoint value | squared distance to the waypoint |
//! | E, V | `e`, `v` | mean and (population) variance over S |

use crate::constraints::cdf::regularized_lower_gamma;
use crate::constraints::cdf::{
    log_normal_cdf, log_regularized_lower_gamma, normal_cdf, normal_pdf,
};
use crate::constraints::{ConstraintSet, Evaluation};
use std::sync::Arc;

/// Largest number of dimensions of a set (the problem parser allows 1–10).
pub const MAX_DIMS: usize = 10;

/// Variances below this count as degenerate (all corners equal): probability 1 or 0 by sign.
const DEGENERATE_VAR: f64 = 1e-300;

/// One constraint acting at a step.
#[derive(Debug, Clone)]
pub enum TaskConstraint {
    /// Stay outside the ball of `radius` around `center`: P(‖x − c‖ − r ≥ 0).
    Repeller {
        /// Obstacle centre.
        center: Vec<f64>,
        /// Obstacle radius.
        radius: f64,
    },
    /// Stay on the side nᵀx ≤ b: P(nᵀx − b ≤ 0).
    Wall {
        /// Plane normal (need not be unit length).
        normal: Vec<f64>,
        /// Plane offset b.
        offset: f64,
    },
    /// Keep dimension `dim` in its range: P(lo < x_dim < hi), exact for the Gaussian marginal
    /// (the joint-range constraint of paper §2.2.2 (1) with identity kinematics).
    Range {
        /// Which dimension.
        dim: usize,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Reach `point` within `tolerance`: P(‖x − p‖² ≤ d²), ‖x − p‖² ~ Gamma by moments.
    Waypoint {
        /// The point.
        point: Vec<f64>,
        /// The tolerance d.
        tolerance: f64,
    },
}

/// How a task-space constraint gets its moments E, V: a point set S of moment matching
/// (method.md §5) or the exact/tangent forms. Not the robot's point set
/// [`crate::constraints::MomentSet`] (unscented sigma points with κ, or corners): here every point
/// has equal weight and the axis points sit at ±2σ. JSON and the CLI spell the variants
/// `corners`, `sigma-points` (also accepted: `axis-points`) and `tangent`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskMoments {
    /// All 2^D corners μ_k ± 2σ_k: the paper's Eq. (3).
    #[default]
    Corners,
    /// The 2D+1 points μ and μ ± 2σ_k e_k (configurable alternative): it contains the mean, so a
    /// mean inside an obstacle is seen even when every corner lies outside it. Equal weights, so
    /// not the unscented sigma points of [`crate::constraints::MomentSet::SigmaPoints`].
    #[serde(rename = "sigma-points", alias = "axis-points")]
    AxisPoints,
    /// No point set: the exact moments where they exist and a tangent half-space for each
    /// obstacle (the default of task-space problems, see the module header of
    /// [`super`]). Walls: the exact Gaussian of nᵀx − b. Waypoints: the exact mean and variance
    /// of ‖x − p‖² (E = Σ σ_k² + δ_k², V = Σ 2σ_k⁴ + 4σ_k²δ_k², δ = μ − p) into the same Gamma.
    /// Repellers: P(nᵀ(x − c) ≥ r) for a unit normal n fixed per step and pass
    /// ([`TaskSpaceSet::with_tangents`]); the half-space lies outside the ball, so this is a
    /// lower bound of the true probability for every n, it can only fall when σ grows (away from
    /// the obstacle), and its gradient pushes the mean along n, to the side the normal names.
    Tangent,
}

impl TaskMoments {
    /// The sign patterns s (x = μ + 2 s∘σ) of the set in `n` dimensions.
    fn signs(self, n: usize) -> Vec<Vec<f64>> {
        match self {
            TaskMoments::Corners => (0..1usize << n)
                .map(|c| {
                    (0..n)
                        .map(|k| if c >> k & 1 == 1 { 1.0 } else { -1.0 })
                        .collect()
                })
                .collect(),
            TaskMoments::Tangent => Vec::new(),
            TaskMoments::AxisPoints => {
                let mut v = vec![vec![0.0; n]];
                for k in 0..n {
                    for s in [1.0, -1.0] {
                        let mut p = vec![0.0; n];
                        p[k] = s;
                        v.push(p);
                    }
                }
                v
            }
        }
    }
}

/// All constraints of one step of a task-space problem.
#[derive(Debug, Clone)]
pub struct TaskSpaceSet {
    n_dims: usize,
    /// Shared, so that a set's clone with other tangents ([`TaskSpaceSet::with_tangents`]) copies
    /// no constraint and no label (the passes rebuild every step's tangents each pass).
    constraints: Arc<[TaskConstraint]>,
    labels: Arc<[String]>,
    signs: Vec<Vec<f64>>,
    mode: TaskMoments,
    /// Per constraint: the unit normal of a repeller's tangent half-space ([`TaskMoments::Tangent`]).
    tangents: Vec<Option<Vec<f64>>>,
}

impl TaskSpaceSet {
    /// A set over `n_dims` dimensions with the paper's corner set; `labels[j]` names
    /// `constraints[j]`.
    ///
    /// # Panics
    /// When `labels` and `constraints` differ in length, a vector is not `n_dims` long, or
    /// `n_dims` exceeds [`MAX_DIMS`] (the problem parser validates all three).
    pub fn new(n_dims: usize, constraints: Vec<TaskConstraint>, labels: Vec<String>) -> Self {
        assert_eq!(constraints.len(), labels.len());
        assert!(n_dims <= MAX_DIMS, "at most {MAX_DIMS} dimensions");
        for c in &constraints {
            let len = match c {
                TaskConstraint::Repeller { center, .. } => center.len(),
                TaskConstraint::Wall { normal, .. } => normal.len(),
                TaskConstraint::Waypoint { point, .. } => point.len(),
                TaskConstraint::Range { dim, .. } => {
                    assert!(*dim < n_dims);
                    n_dims
                }
            };
            assert_eq!(len, n_dims);
        }
        let m = constraints.len();
        Self {
            n_dims,
            constraints: constraints.into(),
            labels: labels.into(),
            signs: TaskMoments::Corners.signs(n_dims),
            mode: TaskMoments::Corners,
            tangents: vec![None; m],
        }
    }

    /// The same set with another moment-matching point set. With [`TaskMoments::Tangent`] every
    /// repeller needs a normal from [`TaskSpaceSet::with_tangents`]; until it has one its
    /// normal is taken from the mean at each evaluation (gradient without ∂n/∂μ).
    pub fn with_moment_set(mut self, set: TaskMoments) -> Self {
        self.signs = set.signs(self.n_dims);
        self.mode = set;
        self
    }

    /// The tangent normals of [`TaskMoments::Tangent`], one per constraint (`None` for
    /// non-repellers); each is normalised here.
    ///
    /// # Panics
    /// When the length differs from the number of constraints or a normal is not `n_dims` long.
    pub fn with_tangents(mut self, tangents: Vec<Option<Vec<f64>>>) -> Self {
        assert_eq!(tangents.len(), self.constraints.len());
        self.tangents = tangents
            .into_iter()
            .map(|t| {
                t.map(|mut n| {
                    assert_eq!(n.len(), self.n_dims);
                    let norm = n.iter().map(|v| v * v).sum::<f64>().sqrt();
                    if norm > 0.0 {
                        n.iter_mut().for_each(|v| *v /= norm);
                    }
                    n
                })
            })
            .collect();
        self
    }

    /// The point set in use.
    pub fn moment_set(&self) -> TaskMoments {
        self.mode
    }

    /// The constraints, in order.
    pub fn constraints(&self) -> &[TaskConstraint] {
        &self.constraints
    }
}

/// Per-corner values and their derivative with respect to the corner point.
fn corner_value(c: &TaskConstraint, x: &[f64], dx: &mut [f64]) -> f64 {
    match c {
        TaskConstraint::Repeller { center, radius } => {
            let dist = x
                .iter()
                .zip(center)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt();
            for (k, d) in dx.iter_mut().enumerate() {
                *d = if dist > 0.0 {
                    (x[k] - center[k]) / dist
                } else {
                    0.0
                };
            }
            dist - radius
        }
        TaskConstraint::Wall { normal, offset } => {
            dx.copy_from_slice(normal);
            x.iter().zip(normal).map(|(a, n)| a * n).sum::<f64>() - offset
        }
        TaskConstraint::Range { dim, .. } => {
            dx.iter_mut()
                .enumerate()
                .for_each(|(k, d)| *d = f64::from(u8::from(k == *dim)));
            x[*dim]
        }
        TaskConstraint::Waypoint { point, .. } => {
            let mut s = 0.0;
            for k in 0..x.len() {
                let e = x[k] - point[k];
                dx[k] = 2.0 * e;
                s += e * e;
            }
            s
        }
    }
}

/// P(X ≤ x) for X ~ Gamma(shape a, rate 1) — the regularised lower incomplete gamma function —
/// returned as (P, ∂P/∂a, ∂P/∂x): the crate's [`regularized_lower_gamma`] (series below a + 1,
/// continued fraction above, so P is 1 far above the mean and 0 far below, with no slow path).
/// `x ≤ 0` or `a ≤ 0` give (0, 0, 0); NaN gives NaN.
///
/// An earlier series-only version here returned P = 0 instead of 1 where x lay ≈ 37–40 σ above a
/// (its first term underflowed) and ran its whole 200 000-term budget where the sum underflowed.
pub fn gamma_p_with_derivatives(a: f64, x: f64) -> (f64, f64, f64) {
    if x <= 0.0 || a <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let p = regularized_lower_gamma(a, x);
    (p.value, p.d_shape, p.d_y)
}

impl ConstraintSet for TaskSpaceSet {
    fn n_dofs(&self) -> usize {
        self.n_dims
    }

    fn n_constraints(&self) -> usize {
        self.constraints.len()
    }

    fn label(&self, j: usize) -> String {
        self.labels[j].clone()
    }

    fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
        let n = self.n_dims;
        let m = self.constraints.len();
        out.reset(m, n, with_gradient);
        out.enable_log_form();
        let n_corners = self.signs.len();
        let inv = 1.0 / n_corners.max(1) as f64;
        // Corner buffers only for the point sets (the tangent estimate needs none).
        let (mut x, mut dx, mut values, mut d_mu, mut d_ls) = if n_corners > 0 {
            (
                vec![0.0; n],
                vec![0.0; n],
                vec![0.0; n_corners],
                vec![0.0; n_corners * n],
                vec![0.0; n_corners * n],
            )
        } else {
            Default::default()
        };
        // ∂E and ∂V by μ_k and by log σ_k (n ≤ MAX_DIMS, checked in `new`).
        let (mut de_mu, mut dv_mu) = ([0.0; MAX_DIMS], [0.0; MAX_DIMS]);
        let (mut de_ls, mut dv_ls) = ([0.0; MAX_DIMS], [0.0; MAX_DIMS]);
        let (de_mu, dv_mu, de_ls, dv_ls) = (
            &mut de_mu[..n],
            &mut dv_mu[..n],
            &mut de_ls[..n],
            &mut dv_ls[..n],
        );
        for (j, c) in self.constraints.iter().enumerate() {
            if let TaskConstraint::Range { dim, lo, hi } = *c {
                // Exact: P = Φ((hi − μ)/σ) − Φ((lo − μ)/σ).
                let (m, sd) = (mu[dim], sigma[dim]);
                let (zh, zl) = ((hi - m) / sd, (lo - m) / sd);
                let p = (normal_cdf(zh) - normal_cdf(zl)).clamp(0.0, 1.0);
                out.probabilities[j] = p;
                out.log_probabilities[j] = p.ln();
                if with_gradient {
                    let (ph, pl) = (normal_pdf(zh), normal_pdf(zl));
                    out.grad_mu[j * n + dim] = -(ph - pl) / sd;
                    out.grad_log_sigma[j * n + dim] = -(ph * zh - pl * zl);
                    if p > 0.0 {
                        out.log_grad_mu[j * n + dim] = out.grad_mu[j * n + dim] / p;
                        out.log_grad_log_sigma[j * n + dim] = out.grad_log_sigma[j * n + dim] / p;
                    }
                }
                continue;
            }
            let (e, v) = if self.mode == TaskMoments::Tangent {
                self.exact_moments(j, mu, sigma, (de_mu, dv_mu, de_ls, dv_ls))
            } else {
                for corner in 0..n_corners {
                    let signs = &self.signs[corner];
                    for k in 0..n {
                        x[k] = mu[k] + 2.0 * signs[k] * sigma[k];
                    }
                    values[corner] = corner_value(c, &x, &mut dx);
                    for k in 0..n {
                        let s = signs[k];
                        d_mu[corner * n + k] = dx[k];
                        d_ls[corner * n + k] = dx[k] * 2.0 * s * sigma[k];
                    }
                }
                let e = values.iter().sum::<f64>() * inv;
                let v = values.iter().map(|a| (a - e) * (a - e)).sum::<f64>() * inv;
                if with_gradient {
                    for k in 0..n {
                        let (mut a, mut b, mut cc, mut d) = (0.0, 0.0, 0.0, 0.0);
                        for corner in 0..n_corners {
                            let r = values[corner] - e;
                            a += d_mu[corner * n + k];
                            cc += d_ls[corner * n + k];
                            b += r * d_mu[corner * n + k];
                            d += r * d_ls[corner * n + k];
                        }
                        // V = mean (v_c − E)²: ∂V = 2 mean (v_c − E) ∂v_c (Σ (v_c − E) = 0).
                        de_mu[k] = a * inv;
                        de_ls[k] = cc * inv;
                        dv_mu[k] = 2.0 * b * inv;
                        dv_ls[k] = 2.0 * d * inv;
                    }
                }
                (e, v)
            };
            let (p, dp_de, dp_dv) = probability_from_moments(c, e, v);
            out.probabilities[j] = p.clamp(0.0, 1.0);
            // ln P and its gradient from P itself where P is far from underflow (the same
            // numbers as the log form's, which also starts from P there); below, the log form.
            let (lp, dlp_de, dlp_dv) = if p >= LOG_FROM_P_MIN && v > DEGENERATE_VAR {
                (p.ln(), dp_de / p, dp_dv / p)
            } else {
                log_probability_from_moments(c, e, v)
            };
            out.log_probabilities[j] = lp.min(0.0);
            if with_gradient {
                for k in 0..n {
                    out.grad_mu[j * n + k] = dp_de * de_mu[k] + dp_dv * dv_mu[k];
                    out.grad_log_sigma[j * n + k] = dp_de * de_ls[k] + dp_dv * dv_ls[k];
                    out.log_grad_mu[j * n + k] = dlp_de * de_mu[k] + dlp_dv * dv_mu[k];
                    out.log_grad_log_sigma[j * n + k] = dlp_de * de_ls[k] + dlp_dv * dv_ls[k];
                }
            }
        }
    }
}

/// Above this P the log form (ln P, ∂ln P = ∂P / P) is taken from P and its gradient, which
/// keep their full relative precision there (Φ through erfc, the Gamma CDF through its series
/// or continued fraction); below it [`log_probability_from_moments`] evaluates ln P directly.
const LOG_FROM_P_MIN: f64 = 1e-12;

/// (P, ∂P/∂E, ∂P/∂V) of constraint `c` from the mean E and variance V of its value.
fn probability_from_moments(c: &TaskConstraint, e: f64, v: f64) -> (f64, f64, f64) {
    if v <= DEGENERATE_VAR {
        let p = match c {
            TaskConstraint::Repeller { .. } => f64::from(u8::from(e >= 0.0)),
            TaskConstraint::Wall { .. } => f64::from(u8::from(e <= 0.0)),
            TaskConstraint::Waypoint { tolerance, .. } => {
                f64::from(u8::from(e <= tolerance * tolerance))
            }
            TaskConstraint::Range { .. } => unreachable!("evaluated exactly"),
        };
        return (p, 0.0, 0.0);
    }
    let sd = v.sqrt();
    match c {
        TaskConstraint::Repeller { .. } => {
            let z = e / sd;
            let phi = normal_pdf(z);
            (normal_cdf(z), phi / sd, -phi * z / (2.0 * v))
        }
        TaskConstraint::Wall { .. } => {
            let z = -e / sd;
            let phi = normal_pdf(z);
            (normal_cdf(z), -phi / sd, -phi * z / (2.0 * v))
        }
        TaskConstraint::Range { .. } => unreachable!("evaluated exactly"),
        TaskConstraint::Waypoint { tolerance, .. } => {
            let e = e.max(1e-300);
            let shape = e * e / v;
            let rate = e / v;
            let d2 = tolerance * tolerance;
            let (p, dp_da, dp_dx) = gamma_p_with_derivatives(shape, rate * d2);
            // shape = E²/V, rate·d² = E d²/V
            let da_de = 2.0 * e / v;
            let da_dv = -e * e / (v * v);
            let dx_de = d2 / v;
            let dx_dv = -e * d2 / (v * v);
            (
                p,
                dp_da * da_de + dp_dx * dx_de,
                dp_da * da_dv + dp_dx * dx_dv,
            )
        }
    }
}

/// The log form of [`probability_from_moments`]: (ln P, ∂ln P/∂E, ∂ln P/∂V), finite where P
/// underflows (Gaussian: [`log_normal_cdf`]; Gamma: [`log_regularized_lower_gamma`]).
fn log_probability_from_moments(c: &TaskConstraint, e: f64, v: f64) -> (f64, f64, f64) {
    if v <= DEGENERATE_VAR {
        let (p, _, _) = probability_from_moments(c, e, v);
        return (p.ln(), 0.0, 0.0);
    }
    let sd = v.sqrt();
    match c {
        TaskConstraint::Repeller { .. } => {
            let z = e / sd;
            let (lp, m) = log_normal_cdf(z);
            (lp, m / sd, -m * z / (2.0 * v))
        }
        TaskConstraint::Wall { .. } => {
            let z = -e / sd;
            let (lp, m) = log_normal_cdf(z);
            (lp, -m / sd, -m * z / (2.0 * v))
        }
        TaskConstraint::Range { .. } => unreachable!("evaluated exactly"),
        TaskConstraint::Waypoint { tolerance, .. } => {
            let e = e.max(1e-300);
            let (shape, d2) = (e * e / v, tolerance * tolerance);
            let (lp, dlp_da, dlp_dx) = log_regularized_lower_gamma(shape, e * d2 / v);
            let (da_de, da_dv) = (2.0 * e / v, -e * e / (v * v));
            let (dx_de, dx_dv) = (d2 / v, -e * d2 / (v * v));
            (
                lp,
                dlp_da * da_de + dlp_dx * dx_de,
                dlp_da * da_dv + dlp_dx * dx_dv,
            )
        }
    }
}

impl TaskSpaceSet {
    /// [`TaskMoments::Tangent`]: E and V of constraint `j`'s value and their derivatives by μ_k and
    /// log σ_k, written into `(de_mu, dv_mu, de_ls, dv_ls)`.
    fn exact_moments(
        &self,
        j: usize,
        mu: &[f64],
        sigma: &[f64],
        (de_mu, dv_mu, de_ls, dv_ls): (&mut [f64], &mut [f64], &mut [f64], &mut [f64]),
    ) -> (f64, f64) {
        let n = self.n_dims;
        // A linear value a·x − b: E = a·μ − b, V = Σ a_k² σ_k².
        let mut linear = |a: &[f64], b: f64| {
            let mut e = -b;
            let mut v = 0.0;
            for k in 0..n {
                e += a[k] * mu[k];
                let s2 = sigma[k] * sigma[k];
                v += a[k] * a[k] * s2;
                de_mu[k] = a[k];
                dv_mu[k] = 0.0;
                de_ls[k] = 0.0;
                dv_ls[k] = 2.0 * a[k] * a[k] * s2;
            }
            (e, v)
        };
        match &self.constraints[j] {
            TaskConstraint::Repeller { center, radius } => {
                let natural;
                let normal = match &self.tangents[j] {
                    Some(t) => t.as_slice(),
                    None => {
                        natural = natural_normal(mu, center);
                        natural.as_slice()
                    }
                };
                let b = normal.iter().zip(center).map(|(a, c)| a * c).sum::<f64>() + radius;
                linear(normal, b)
            }
            TaskConstraint::Wall { normal, offset } => linear(normal, *offset),
            TaskConstraint::Waypoint { point, .. } => {
                let (mut e, mut v) = (0.0, 0.0);
                for k in 0..n {
                    let d = mu[k] - point[k];
                    let s2 = sigma[k] * sigma[k];
                    e += s2 + d * d;
                    v += 2.0 * s2 * s2 + 4.0 * s2 * d * d;
                    de_mu[k] = 2.0 * d;
                    de_ls[k] = 2.0 * s2;
                    dv_mu[k] = 8.0 * s2 * d;
                    dv_ls[k] = 8.0 * s2 * s2 + 8.0 * s2 * d * d;
                }
                (e, v)
            }
            TaskConstraint::Range { .. } => unreachable!("evaluated exactly"),
        }
    }
}

/// The unit vector from `center` to `x` (the first axis when they coincide).
pub fn natural_normal(x: &[f64], center: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = x.iter().zip(center).map(|(a, b)| a - b).collect();
    let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
    if norm > 0.0 {
        v.iter_mut().for_each(|a| *a /= norm);
    } else {
        v.iter_mut()
            .enumerate()
            .for_each(|(k, a)| *a = f64::from(u8::from(k == 0)));
    }
    v
}

/// The tangent normal of step mean `x` for an obstacle (`center`, `radius`) whose side is the
/// unit vector `side` (chosen once per obstacle): when `x` lies inside the ball, or behind it as
/// seen from the side (its component along `side` below the ball's surface), the normal of the
/// surface point reached by moving `x` along `side`; elsewhere the direction from the centre to
/// `x` (the tangent at the nearest surface point). Continuous in `x` where the two meet.
pub fn side_normal(x: &[f64], center: &[f64], radius: f64, side: &[f64]) -> Vec<f64> {
    // v = x − c is formed on the fly (one vector, the result, is allocated).
    let v = || x.iter().zip(center).map(|(a, b)| a - b);
    let along: f64 = v().zip(side).map(|(a, b)| a * b).sum();
    let mut perp: Vec<f64> = v().zip(side).map(|(a, s)| a - along * s).collect();
    let perp2: f64 = perp.iter().map(|a| a * a).sum();
    if perp2 < radius * radius {
        let h = (radius * radius - perp2).sqrt();
        if along < h {
            perp.iter_mut()
                .zip(side)
                .for_each(|(p, s)| *p = (*p + h * s) / radius);
            return perp;
        }
    }
    natural_normal(x, center)
}

mod bounds;
#[cfg(test)]
mod tests;
