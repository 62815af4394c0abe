//! Discrete DMP (Ijspeert, Nakanishi, Hoffmann, Pastor, Schaal 2013) from one demonstration, with
//! the goal scaling of `../shared/notes/baselines.md`, behind [`MotionGenerator`].
//!
//! Per dimension, with phase z(t) = exp(−α_z t/τ), α_z = −ln 0.01:
//!
//! τ²ÿ = α_y(β_y(g − y) − τẏ) + f(z),  f(z) = z (g − y₀) Σψ_i w_i / Σψ_i,  ψ_i = exp(−h_i (z − c_i)²).
//!
//! Imitation: f_target = τ²ÿ − α_y(β_y(g − y) − τẏ) from finite differences of the demonstration,
//! ridge regression on z ψ̄. Reproduction: RK4 with [`DmpConfig::substeps`] steps between samples,
//! starting at rest. Via-points are not supported (as the paper says).
//!
//! The (g − y₀) factor is what makes a DMP mirror or flip a detour when the start–goal relation
//! changes. In a dimension where the *demonstration's* g − y₀ is (nearly) zero the factor is
//! ill-conditioned: the learned weights grow as 1/(g − y₀) and any new start–goal pair rescales the
//! detour by an arbitrary ratio. [`DmpConfig::min_goal_span_m`] guards this: a dimension whose
//! demonstrated |g − y₀| is below it keeps its forcing term unscaled (factor 1), which only ever
//! helps the DMP. Set it to 0 for the unguarded textbook form.
//!
//! | symbol | code           | meaning                                  |
//! |--------|----------------|------------------------------------------|
//! | τ      | `tau_s`        | movement duration, s                      |
//! | z      | `phase`        | canonical phase, 1 → 0.01                 |
//! | α_y, β_y | `alpha_y`, `beta_y` | spring-damper gains (25, 25/4)     |
//! | c_i, h_i | `centres`, `widths` | basis centres and widths in phase  |
//! | w      | `weights`      | forcing weights per dimension             |

use nalgebra::{DMatrix, DVector, Vector3};
use tcpromp::demo::Trajectory;
use tcpromp::generalize::{MotionGenerator, Task};
use tcpromp::{Error, Result};

/// DMP settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DmpConfig {
    /// Number of basis functions per dimension.
    pub n_basis: usize,
    /// Spring gain α_y.
    pub alpha_y: f64,
    /// Damper gain β_y (α_y/4 for critical damping).
    pub beta_y: f64,
    /// Canonical decay α_z (z(τ) = exp(−α_z)).
    pub alpha_z: f64,
    /// Ridge factor, relative to the mean diagonal of the normal equations.
    pub ridge: f64,
    /// RK4 steps between two output samples.
    pub substeps: usize,
    /// Demonstrated |g − y₀| below which a dimension's forcing term is not rescaled, m.
    pub min_goal_span_m: f64,
}

impl Default for DmpConfig {
    fn default() -> Self {
        Self {
            n_basis: 25,
            alpha_y: 25.0,
            beta_y: 25.0 / 4.0,
            alpha_z: -(0.01f64.ln()),
            ridge: 1e-8,
            substeps: 10,
            min_goal_span_m: 0.01,
        }
    }
}

/// The demonstration's times from 0 (s), after checking what DMPs and VMPs both need to learn:
/// at least 3 steps and 2 basis functions (`basis` names them: "basis functions", "kernels").
pub(crate) fn times_from_zero(
    demonstration: &Trajectory,
    method: &str,
    n_basis: usize,
    basis: &str,
) -> Result<Vec<f64>> {
    let n = demonstration.len();
    if n < 3 || n_basis < 2 {
        return Err(Error::invalid(
            format!("{method} input"),
            format!("{n} steps and {n_basis} {basis}; at least 3 and 2 are needed"),
        ));
    }
    let t0 = demonstration.times_s[0];
    Ok(demonstration.times_s.iter().map(|t| t - t0).collect())
}

/// A DMP learned from one 3-D demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Dmp {
    /// Settings.
    pub config: DmpConfig,
    /// Movement duration τ, s.
    pub tau_s: f64,
    /// Output times of the demonstration, s (from 0).
    pub times_s: Vec<f64>,
    /// Demonstrated start y₀.
    pub start: Vector3<f64>,
    /// Demonstrated goal g.
    pub goal: Vector3<f64>,
    /// Basis centres c_i in phase.
    pub centres: Vec<f64>,
    /// Basis widths h_i.
    pub widths: Vec<f64>,
    /// Forcing weights per dimension (3 × n_basis), multiplied by the demonstrated (g − y₀) of the
    /// dimension, so that f(z) = s_d z ψ̄ᵀ u_d with s_d the goal-scaling ratio.
    pub weights: [DVector<f64>; 3],
}

impl Dmp {
    /// Learns a DMP from a demonstration (≥ 3 steps, uniform or not in time).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for fewer than 3 steps or fewer than 2 basis functions.
    pub fn learn(demonstration: &Trajectory, config: DmpConfig) -> Result<Self> {
        let times = times_from_zero(demonstration, "DMP", config.n_basis, "basis functions")?;
        let n = times.len();
        let tau = times[n - 1];
        let centres: Vec<f64> = (0..config.n_basis)
            .map(|i| (-config.alpha_z * i as f64 / (config.n_basis - 1) as f64).exp())
            .collect();
        let widths: Vec<f64> = (0..config.n_basis)
            .map(|i| {
                let j = i.min(config.n_basis - 2);
                // Neighbouring kernels cross at half height.
                4.0 * std::f64::consts::LN_2 / (centres[j] - centres[j + 1]).powi(2)
            })
            .collect();
        let (start, goal) = (demonstration.positions[0], demonstration.positions[n - 1]);
        let mut phi = DMatrix::zeros(n, config.n_basis);
        for (t, &time) in times.iter().enumerate() {
            let z = (-config.alpha_z * time / tau).exp();
            let row = normalised_basis(z, &centres, &widths);
            for (i, v) in row.iter().enumerate() {
                phi[(t, i)] = z * v;
            }
        }
        let mut gram = phi.transpose() * &phi;
        let lambda = config.ridge * gram.trace() / config.n_basis as f64;
        for i in 0..config.n_basis {
            gram[(i, i)] += lambda;
        }
        let chol = gram.cholesky().ok_or_else(|| Error::NotPositiveDefinite {
            what: "DMP normal equations".into(),
            reason: "use fewer basis functions or more samples".into(),
        })?;
        let weights = [0, 1, 2].map(|d| {
            let y: Vec<f64> = demonstration.positions.iter().map(|p| p[d]).collect();
            let yd = gradient(&y, &times);
            let ydd = gradient(&yd, &times);
            let target = DVector::from_fn(n, |t, _| {
                tau * tau * ydd[t]
                    - config.alpha_y * (config.beta_y * (goal[d] - y[t]) - tau * yd[t])
            });
            chol.solve(&(phi.transpose() * target))
        });
        Ok(Self {
            config,
            tau_s: tau,
            times_s: times,
            start,
            goal,
            centres,
            widths,
            weights,
        })
    }

    /// The goal-scaling ratio s_d = (g' − y₀')_d / (g − y₀)_d per dimension (1 where the
    /// demonstrated span is below [`DmpConfig::min_goal_span_m`]).
    pub fn goal_scaling(&self, start: &Vector3<f64>, goal: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|d, _| {
            let span = self.goal[d] - self.start[d];
            if span.abs() < self.config.min_goal_span_m.max(1e-12) {
                1.0
            } else {
                (goal[d] - start[d]) / span
            }
        })
    }

    fn forcing(&self, z: f64, scaling: &Vector3<f64>) -> Vector3<f64> {
        let psi = normalised_basis(z, &self.centres, &self.widths);
        Vector3::from_fn(|d, _| scaling[d] * z * psi.dot(&self.weights[d]))
    }

    /// Integrates the DMP from `start` (at rest) towards `goal` and samples it at the
    /// demonstration's times (T positions).
    pub fn rollout(&self, start: &Vector3<f64>, goal: &Vector3<f64>) -> Vec<Vector3<f64>> {
        let c = &self.config;
        let tau = self.tau_s;
        let scaling = self.goal_scaling(start, goal);
        // State: y and v = τẏ; τ v̇ = α_y(β_y(g − y) − v) + f(z), τ ẏ = v, z = exp(−α_z t/τ).
        let deriv = |t: f64, y: &Vector3<f64>, v: &Vector3<f64>| {
            let z = (-c.alpha_z * t / tau).exp();
            let vd = ((goal - y) * c.beta_y - v) * c.alpha_y + self.forcing(z, &scaling);
            (v / tau, vd / tau)
        };
        let mut y = *start;
        let mut v = Vector3::zeros();
        let mut out = Vec::with_capacity(self.times_s.len());
        out.push(y);
        for w in self.times_s.windows(2) {
            let h = (w[1] - w[0]) / c.substeps.max(1) as f64;
            let mut t = w[0];
            for _ in 0..c.substeps.max(1) {
                let (k1y, k1v) = deriv(t, &y, &v);
                let (k2y, k2v) = deriv(t + h / 2.0, &(y + k1y * (h / 2.0)), &(v + k1v * (h / 2.0)));
                let (k3y, k3v) = deriv(t + h / 2.0, &(y + k2y * (h / 2.0)), &(v + k2v * (h / 2.0)));
                let (k4y, k4v) = deriv(t + h, &(y + k3y * h), &(v + k3v * h));
                y += (k1y + k2y * 2.0 + k3y * 2.0 + k4y) * (h / 6.0);
                v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
                t += h;
            }
            out.push(y);
        }
        out
    }
}

/// ψ̄_i(z) = ψ_i / Σψ.
fn normalised_basis(z: f64, centres: &[f64], widths: &[f64]) -> DVector<f64> {
    let psi = DVector::from_iterator(
        centres.len(),
        centres
            .iter()
            .zip(widths)
            .map(|(c, h)| (-h * (z - c).powi(2)).exp()),
    );
    let sum = psi.sum();
    if sum > 1e-300 { psi / sum } else { psi }
}

/// Second-order finite-difference derivative on a (possibly non-uniform) grid; one-sided second
/// order at the ends.
fn gradient(y: &[f64], t: &[f64]) -> Vec<f64> {
    let n = y.len();
    let mut d = vec![0.0; n];
    for i in 1..n - 1 {
        let (h0, h1) = (t[i] - t[i - 1], t[i + 1] - t[i]);
        d[i] = (h0 * h0 * y[i + 1] - h1 * h1 * y[i - 1] + (h1 * h1 - h0 * h0) * y[i])
            / (h0 * h1 * (h0 + h1));
    }
    d[0] = (y[1] - y[0]) / (t[1] - t[0]);
    d[n - 1] = (y[n - 1] - y[n - 2]) / (t[n - 1] - t[n - 2]);
    d
}

/// The DMP behind the [`MotionGenerator`] seam: learns from the demonstration and rolls out to the
/// task's start and end. Output has no orientations.
#[derive(Debug, Clone, Copy, Default)]
pub struct DmpGenerator {
    /// Settings.
    pub config: DmpConfig,
}

impl MotionGenerator for DmpGenerator {
    fn name(&self) -> &str {
        "dmp"
    }

    fn supports_via_points(&self) -> bool {
        false
    }

    fn generate(&self, demonstration: &Trajectory, task: &Task) -> Result<Trajectory> {
        if !task.via_points.is_empty() {
            return Err(Error::invalid(
                "via-points",
                "a DMP cannot pass through intermediate via-points; use VMP or our generaliser",
            ));
        }
        let dmp = Dmp::learn(demonstration, self.config)?;
        Trajectory::new(
            demonstration.times_s.clone(),
            dmp.rollout(&task.start, &task.end),
            None,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_is_exact_for_quadratics_inside() {
        let t = [0.0, 0.1, 0.3, 0.35, 0.6];
        let y: Vec<f64> = t.iter().map(|x| x * x).collect();
        let d = gradient(&y, &t);
        for i in 1..4 {
            assert!((d[i] - 2.0 * t[i]).abs() < 1e-12);
        }
    }
}
