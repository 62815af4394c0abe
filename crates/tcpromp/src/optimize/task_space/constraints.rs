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
    constraints: Vec<TaskConstraint>,
    labels: Vec<String>,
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
            constraints,
            labels,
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
            let (lp, dlp_de, dlp_dv) = log_probability_from_moments(c, e, v);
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
    let v: Vec<f64> = x.iter().zip(center).map(|(a, b)| a - b).collect();
    let along: f64 = v.iter().zip(side).map(|(a, b)| a * b).sum();
    let perp: Vec<f64> = v.iter().zip(side).map(|(a, s)| a - along * s).collect();
    let perp2: f64 = perp.iter().map(|a| a * a).sum();
    if perp2 < radius * radius {
        let h = (radius * radius - perp2).sqrt();
        if along < h {
            return perp
                .iter()
                .zip(side)
                .map(|(p, s)| (p + h * s) / radius)
                .collect();
        }
    }
    natural_normal(x, center)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set() -> TaskSpaceSet {
        TaskSpaceSet::new(
            2,
            vec![
                TaskConstraint::Repeller {
                    center: vec![0.3, -0.2],
                    radius: 0.4,
                },
                TaskConstraint::Wall {
                    normal: vec![0.6, 0.8],
                    offset: 0.5,
                },
                TaskConstraint::Waypoint {
                    point: vec![0.1, 0.2],
                    tolerance: 0.5,
                },
                TaskConstraint::Range {
                    dim: 1,
                    lo: 0.1,
                    hi: 0.6,
                },
            ],
            vec![
                "repeller".into(),
                "wall".into(),
                "waypoint".into(),
                "range".into(),
            ],
        )
    }

    #[test]
    fn gradients_match_central_differences() {
        for moments in [TaskMoments::Corners, TaskMoments::AxisPoints] {
            check_gradients(&set().with_moment_set(moments));
        }
    }

    #[test]
    fn sigma_points_see_a_mean_inside_an_obstacle_that_corners_miss() {
        let one = |m: TaskMoments| {
            let s = TaskSpaceSet::new(
                2,
                vec![TaskConstraint::Repeller {
                    center: vec![0.0, 0.0],
                    radius: 0.5,
                }],
                vec!["r".into()],
            )
            .with_moment_set(m);
            let mut e = Evaluation::default();
            s.evaluate(&[0.05, 0.0], &[0.5, 0.5], false, &mut e);
            e.probabilities[0]
        };
        assert!(one(TaskMoments::Corners) > 0.99);
        assert!(one(TaskMoments::AxisPoints) < 0.9);
    }

    fn check_gradients(s: &TaskSpaceSet) {
        let mu = [0.2, 0.35];
        let ls = [(0.15f64).ln(), (0.1f64).ln()];
        let sig = |l: &[f64; 2]| [l[0].exp(), l[1].exp()];
        let mut e = Evaluation::default();
        s.evaluate(&mu, &sig(&ls), true, &mut e);
        let h = 1e-6;
        let mut ep = Evaluation::default();
        let mut em = Evaluation::default();
        for k in 0..2 {
            let (mut mp, mut mm) = (mu, mu);
            mp[k] += h;
            mm[k] -= h;
            s.evaluate(&mp, &sig(&ls), false, &mut ep);
            s.evaluate(&mm, &sig(&ls), false, &mut em);
            for j in 0..4 {
                let fd = (ep.probabilities[j] - em.probabilities[j]) / (2.0 * h);
                let g = e.grad_mu[j * 2 + k];
                assert!(
                    (fd - g).abs() < 1e-5 * (1.0 + g.abs()),
                    "mu c{j} k{k}: {g} vs {fd}"
                );
            }
            let (mut lp, mut lm) = (ls, ls);
            lp[k] += h;
            lm[k] -= h;
            s.evaluate(&mu, &sig(&lp), false, &mut ep);
            s.evaluate(&mu, &sig(&lm), false, &mut em);
            for j in 0..4 {
                let fd = (ep.probabilities[j] - em.probabilities[j]) / (2.0 * h);
                let g = e.grad_log_sigma[j * 2 + k];
                assert!(
                    (fd - g).abs() < 1e-5 * (1.0 + g.abs()),
                    "ls c{j} k{k}: {g} vs {fd}"
                );
            }
        }
    }

    /// Where the first series term underflows (x ≈ 37–40 σ from a) the value is still exact: 1
    /// above the mean, 0 below (statrs' `gamma_lr` as the oracle); the two cases of a Table 4
    /// trace where a series-only version ran 200 000 terms.
    #[test]
    fn gamma_p_is_exact_where_the_first_series_term_underflows() {
        use statrs::function::gamma::gamma_lr;
        for a in [53.2, 613.7, 5710.6, 9108.4, 4e4] {
            for sd in [-39.0, -37.5, 37.5, 39.0] {
                let x: f64 = a + sd * f64::sqrt(a);
                if x <= 0.0 {
                    continue;
                }
                let (p, da, _) = gamma_p_with_derivatives(a, x);
                let exact = gamma_lr(a, x);
                assert!((p - exact).abs() < 1e-15, "a {a} x {x}: {p} vs {exact}");
                assert!(da.abs() < 1e-12, "a {a} x {x}: dP/da {da}");
                assert!((p - if sd > 0.0 { 1.0 } else { 0.0 }).abs() < 1e-15);
            }
        }
        for (a, x) in [
            (9108.403955217193, 5260.303775118747),
            (613.6715591959974, 80.62813974351441),
        ] {
            let (p, da, _) = gamma_p_with_derivatives(a, x);
            assert!(
                p.abs() < 1e-300 && da.abs() < 1e-300,
                "a {a} x {x}: {p} {da}"
            );
        }
    }

    #[test]
    fn gamma_series_matches_statrs_and_its_shape_derivative_central_differences() {
        for &(a, x) in &[
            (0.5, 0.2),
            (2.0, 1.5),
            (10.0, 14.0),
            (300.0, 280.0),
            (1e4, 1.02e4),
        ] {
            let (p, da, dx) = gamma_p_with_derivatives(a, x);
            let reference = statrs::function::gamma::gamma_lr(a, x);
            assert!(
                (p - reference).abs() < 1e-12,
                "P({a},{x}) {p} vs {reference}"
            );
            let h = 1e-6 * a;
            let fd_a = (gamma_p_with_derivatives(a + h, x).0
                - gamma_p_with_derivatives(a - h, x).0)
                / (2.0 * h);
            let hx = 1e-6 * x;
            let fd_x = (gamma_p_with_derivatives(a, x + hx).0
                - gamma_p_with_derivatives(a, x - hx).0)
                / (2.0 * hx);
            assert!(
                (da - fd_a).abs() < 1e-6 * (1.0 + da.abs()),
                "dP/da {da} vs {fd_a}"
            );
            assert!(
                (dx - fd_x).abs() < 1e-6 * (1.0 + dx.abs()),
                "dP/dx {dx} vs {fd_x}"
            );
        }
    }

    #[test]
    fn a_wall_matches_the_closed_form_of_the_corner_set() {
        #![allow(clippy::needless_range_loop)]
        // Corner set of a linear map: E = nᵀμ − b, V = 4 Σ n_k² σ_k².
        let s = set();
        let mut e = Evaluation::default();
        s.evaluate(&[0.2, 0.35], &[0.15, 0.1], false, &mut e);
        let mean = 0.6 * 0.2 + 0.8 * 0.35 - 0.5;
        let sd = (4.0 * (0.36 * 0.0225 + 0.64 * 0.01f64)).sqrt();
        assert!((e.probabilities[1] - normal_cdf(-mean / sd)).abs() < 1e-14);
    }

    #[test]
    fn degenerate_variance_gives_zero_or_one_not_nan() {
        let s = TaskSpaceSet::new(
            2,
            vec![TaskConstraint::Repeller {
                center: vec![0.0, 0.0],
                radius: 0.5,
            }],
            vec!["r".into()],
        );
        let mut e = Evaluation::default();
        // μ at the centre: every corner is at the same distance 2√2 σ.
        s.evaluate(&[0.0, 0.0], &[0.1, 0.1], true, &mut e);
        assert!((e.probabilities[0]).abs() < 1e-15);
        s.evaluate(&[0.0, 0.0], &[1.0, 1.0], true, &mut e);
        assert!((e.probabilities[0] - 1.0).abs() < 1e-15);
        assert!(e.grad_mu.iter().all(|g| g.is_finite()));
    }

    /// ln Φ and its derivative against ln(Φ) where Φ is representable, and against central
    /// differences of ln Φ itself down to x = −200 (Φ ≈ 10⁻⁸⁶⁸⁹, far below f64).
    #[test]
    fn log_normal_cdf_matches_ln_phi_and_its_central_differences() {
        use crate::constraints::cdf::log_normal_cdf;
        for x in [-8.0, -5.5, -1.0, 0.0, 2.0] {
            let (lp, d) = log_normal_cdf(x);
            let reference = normal_cdf(x).ln();
            assert!(
                (lp - reference).abs() <= 1e-14 * reference.abs().max(1.0),
                "{x}: {lp} vs {reference}"
            );
            let reference_d = normal_pdf(x) / normal_cdf(x);
            assert!(
                (d - reference_d).abs() <= 1e-14 * reference_d.max(1.0),
                "{x}: {d} vs {reference_d}"
            );
        }
        // Beyond −8, the continued fraction against ln(erfc(−x/√2)/2) of Python's math.erfc
        // (statrs' erfc is 1e-12 off there: −39.1973964281651 at −8.5).
        for (x, reference) in [
            (-8.5, -39.197396428217665),
            (-11.4, -68.34010387363433),
            (-20.0, -203.91715537109724),
            (-37.0, -689.0305855768905),
        ] {
            let (lp, _) = log_normal_cdf(x);
            assert!(
                (lp - reference).abs() <= 1e-14 * reference.abs(),
                "{x}: {lp} vs {reference}"
            );
        }
        for x in [-200.0, -60.0, -39.0, -11.4, -6.0] {
            let (lp, d) = log_normal_cdf(x);
            assert!(lp.is_finite() && d.is_finite() && d > 0.0);
            let h = 1e-5;
            let fd = (log_normal_cdf(x + h).0 - log_normal_cdf(x - h).0) / (2.0 * h);
            assert!((fd - d).abs() <= 1e-6 * d, "{x}: {d} vs {fd}");
        }
    }

    /// ln P(k, y) against ln of statrs' P where representable, and its derivatives against
    /// central differences, also where P ≈ 10⁻³⁰ and where P underflows (k = 2000, y = 100).
    #[test]
    fn log_lower_gamma_matches_statrs_and_central_differences() {
        use crate::constraints::cdf::log_regularized_lower_gamma as lg;
        use statrs::function::gamma::gamma_lr;
        for (k, y) in [
            (2.0, 1.5),
            (50.0, 20.0),
            (613.7, 400.0),
            (300.0, 280.0),
            (10.0, 14.0),
        ] {
            let (lp, _, _) = lg(k, y);
            let reference = gamma_lr(k, y).ln();
            assert!(
                (lp - reference).abs() <= 1e-10 * reference.abs().max(1.0),
                "{k} {y}: {lp} vs {reference}"
            );
        }
        // P(70, 12) ≈ 1e-30; P(2000, 100) ≈ 1e-3600.
        let (lp30, _, _) = lg(70.0, 12.0);
        assert!(
            (lp30 / std::f64::consts::LN_10 + 30.0).abs() < 5.0,
            "{lp30}"
        );
        for (k, y) in [(70.0, 12.0), (2000.0, 100.0), (5.0, 3.0)] {
            let (lp, dk, dy) = lg(k, y);
            assert!(lp.is_finite());
            let (hk, hy) = (1e-6 * k, 1e-6 * y);
            let fdk = (lg(k + hk, y).0 - lg(k - hk, y).0) / (2.0 * hk);
            let fdy = (lg(k, y + hy).0 - lg(k, y - hy).0) / (2.0 * hy);
            assert!(
                (fdk - dk).abs() <= 1e-5 * dk.abs().max(1.0),
                "{k} {y}: d/dk {dk} vs {fdk}"
            );
            assert!(
                (fdy - dy).abs() <= 1e-5 * dy.abs().max(1.0),
                "{k} {y}: d/dy {dy} vs {fdy}"
            );
        }
    }

    /// The set's log-form gradient rows against central differences of its ln F, at a wall with
    /// F ≈ 10⁻³⁰, a repeller (tangent) with F ≈ 10⁻³⁰ and a waypoint with F ≈ 10⁻³⁰, for
    /// both point sets.
    #[test]
    fn log_form_gradients_match_central_differences_at_f_1e_minus_30() {
        let wall = TaskConstraint::Wall {
            normal: vec![0.6, 0.8],
            offset: 0.5,
        };
        let rep = TaskConstraint::Repeller {
            center: vec![0.0, 0.0],
            radius: 1.0,
        };
        let way = TaskConstraint::Waypoint {
            point: vec![0.0, 0.0],
            tolerance: 0.3,
        };
        let cases: Vec<(TaskConstraint, [f64; 2], [f64; 2], TaskMoments)> = vec![
            // nᵀμ − b = 1.14·… chosen so that z ≈ −11.4 (exact moments: sd = 0.1).
            (
                wall.clone(),
                [0.6 * 1.64, 0.8 * 1.64],
                [0.1, 0.1],
                TaskMoments::Tangent,
            ),
            (
                wall,
                [0.6 * 2.78, 0.8 * 2.78],
                [0.1, 0.1],
                TaskMoments::Corners,
            ),
            (rep, [0.1, 0.43], [0.06, 0.05], TaskMoments::Tangent),
            (way, [1.2, 0.0], [0.1, 0.1], TaskMoments::Tangent),
        ];
        for (c, mu, sigma, mode) in cases {
            let mut s = TaskSpaceSet::new(2, vec![c], vec!["c".into()]).with_moment_set(mode);
            if mode == TaskMoments::Tangent
                && matches!(s.constraints[0], TaskConstraint::Repeller { .. })
            {
                s = s.with_tangents(vec![Some(vec![0.0, 1.0])]);
            }
            let mut e = Evaluation::default();
            s.evaluate(&mu, &sigma, true, &mut e);
            let lp = e.log_probabilities[0];
            assert!(
                lp < -55.0 && lp > -85.0,
                "{mode:?}: ln F {lp} is not about ln 1e-30"
            );
            let ls = [sigma[0].ln(), sigma[1].ln()];
            let lnf = |m: [f64; 2], l: [f64; 2]| {
                let mut ev = Evaluation::default();
                s.evaluate(&m, &[l[0].exp(), l[1].exp()], false, &mut ev);
                ev.log_probabilities[0]
            };
            let h = 1e-6;
            for k in 0..2 {
                let (mut mp, mut mm) = (mu, mu);
                mp[k] += h;
                mm[k] -= h;
                let fd = (lnf(mp, ls) - lnf(mm, ls)) / (2.0 * h);
                let g = e.log_grad_mu[k];
                let norm = e.log_grad_mu[0].hypot(e.log_grad_mu[1]);
                assert!(norm > 1.0, "{mode:?}: a useful gradient, not {norm}");
                assert!(
                    (fd - g).abs() <= 1e-5 * g.abs().max(1.0),
                    "{mode:?} mu{k}: {g} vs {fd}"
                );
                let (mut lp_, mut lm) = (ls, ls);
                lp_[k] += h;
                lm[k] -= h;
                let fd = (lnf(mu, lp_) - lnf(mu, lm)) / (2.0 * h);
                let g = e.log_grad_log_sigma[k];
                assert!(
                    (fd - g).abs() <= 1e-5 * g.abs().max(1.0),
                    "{mode:?} ls{k}: {g} vs {fd}"
                );
            }
        }
    }

    /// A step that starts at F ≈ 10⁻³⁰, and one whose F underflows to 0, are driven to α by
    /// Algorithm 1's step optimisation (the log form of the Lagrangian's term).
    #[test]
    fn a_step_starting_at_underflowing_f_reaches_alpha() {
        use crate::optimize::{StepOptions, StepStatus, optimize_step};
        let s = TaskSpaceSet::new(
            2,
            vec![TaskConstraint::Wall {
                normal: vec![0.0, 1.0],
                offset: 0.0,
            }],
            vec!["wall".into()],
        )
        .with_moment_set(TaskMoments::Tangent);
        for (y, what) in [(1.14, "F ≈ 1e-30"), (5.0, "F = 0 in f64")] {
            let (mu0, sigma0) = ([0.0, y], [0.1, 0.1]);
            let mut e = Evaluation::default();
            s.evaluate(&mu0, &sigma0, false, &mut e);
            assert!(e.probabilities[0] < 1e-29, "{what}: {}", e.probabilities[0]);
            let r = optimize_step(0, &s, &mu0, &sigma0, &[0.95], &StepOptions::default());
            assert!(
                matches!(r.status, StepStatus::Converged | StepStatus::MaxIters),
                "{what}: {:?} F {:?}",
                r.status,
                r.probabilities
            );
            assert!(
                r.probabilities[0] >= 0.95 - 1e-4,
                "{what}: {:?}",
                r.probabilities
            );
        }
    }
}
