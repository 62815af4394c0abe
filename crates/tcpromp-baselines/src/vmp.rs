//! Via-point movement primitives (Zhou, Gao, Asfour 2019) behind [`MotionGenerator`]
//! (`../shared/notes/baselines.md`).
//!
//! Phase x runs linearly from 1 (start) to 0 (goal). y(x) = h(x) + f(x) with the shape term
//! f(x) = Ψ(x)ᵀ w over [`VmpConfig::n_kernels`] unnormalised Gaussian kernels, fitted by ridge
//! regression (λ = [`VmpConfig::ridge`]) to y_demo − h_demo, where h_demo is the straight line from
//! the demonstrated start to goal.
//!
//! For a task, start, goal and every via-point (x_v, y_v) become virtual points h_v = y_v − f(x_v)
//! and h is the piecewise-linear curve through them in phase order, so y passes exactly through the
//! start, the goal and each via-point. The corners of h are the high-acceleration transitions
//! Table 3 measures; they are kept, as the method defines them.
//!
//! | symbol | code        | meaning                                   |
//! |--------|-------------|-------------------------------------------|
//! | x      | `phase`     | 1 − t/τ                                    |
//! | h(x)   | `elementary`| piecewise-linear elementary trajectory     |
//! | f(x)   | `shape`     | kernel shape term                          |
//! | w      | `weights`   | kernel weights, 3 × n_kernels              |

use nalgebra::{DMatrix, DVector, Vector3};
use tcpromp::demo::Trajectory;
use tcpromp::generalize::{MotionGenerator, Task};
use tcpromp::{Error, Result};

/// VMP settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VmpConfig {
    /// Number of Gaussian kernels on [0, 1].
    pub n_kernels: usize,
    /// Ridge factor λ of the weight regression.
    pub ridge: f64,
}

impl Default for VmpConfig {
    fn default() -> Self {
        Self {
            n_kernels: 30,
            ridge: 0.01,
        }
    }
}

/// A VMP learned from one demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct Vmp {
    /// Settings.
    pub config: VmpConfig,
    /// Output times (the demonstration's), s.
    pub times_s: Vec<f64>,
    /// Kernel centres in phase.
    pub centres: Vec<f64>,
    /// Kernel width h (ψ = exp(−h (x − c)²)).
    pub width: f64,
    /// Weights per dimension.
    pub weights: [DVector<f64>; 3],
}

impl Vmp {
    /// Learns the shape term from a demonstration (≥ 3 steps).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for fewer than 3 steps or 2 kernels; [`Error::NotPositiveDefinite`]
    /// when the regression is singular (λ = 0 with too few samples).
    pub fn learn(demonstration: &Trajectory, config: VmpConfig) -> Result<Self> {
        let times_s =
            crate::dmp::times_from_zero(demonstration, "VMP", config.n_kernels, "kernels")?;
        let n = times_s.len();
        let tau = demonstration.duration_s();
        let centres: Vec<f64> = (0..config.n_kernels)
            .map(|i| i as f64 / (config.n_kernels - 1) as f64)
            .collect();
        // Kernel standard deviation = centre spacing.
        let spacing = 1.0 / (config.n_kernels - 1) as f64;
        let width = 1.0 / (2.0 * spacing * spacing);
        let phases: Vec<f64> = times_s.iter().map(|t| 1.0 - t / tau).collect();
        let psi = DMatrix::from_fn(n, config.n_kernels, |t, i| {
            (-width * (phases[t] - centres[i]).powi(2)).exp()
        });
        let mut gram = psi.transpose() * &psi;
        for i in 0..config.n_kernels {
            gram[(i, i)] += config.ridge;
        }
        let chol = gram.cholesky().ok_or_else(|| Error::NotPositiveDefinite {
            what: "VMP normal equations".into(),
            reason: "use a positive ridge factor".into(),
        })?;
        let (y0, g) = (demonstration.start(), demonstration.end());
        let weights = [0, 1, 2].map(|d| {
            let target = DVector::from_fn(n, |t, _| {
                let x = phases[t];
                demonstration.positions[t][d] - (x * y0[d] + (1.0 - x) * g[d])
            });
            chol.solve(&(psi.transpose() * target))
        });
        Ok(Self {
            config,
            times_s,
            centres,
            width,
            weights,
        })
    }

    /// The shape term f(x).
    pub fn shape(&self, phase: f64) -> Vector3<f64> {
        let psi = DVector::from_iterator(
            self.centres.len(),
            self.centres
                .iter()
                .map(|c| (-self.width * (phase - c).powi(2)).exp()),
        );
        Vector3::from_fn(|d, _| psi.dot(&self.weights[d]))
    }

    /// The trajectory through `start`, the via-points `(step, position)` and `goal`, sampled at the
    /// demonstration's times.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a via step outside 1..=T−2 or two via-points at one step.
    pub fn generate(
        &self,
        start: &Vector3<f64>,
        goal: &Vector3<f64>,
        via_points: &[(usize, Vector3<f64>)],
    ) -> Result<Vec<Vector3<f64>>> {
        let n = self.times_s.len();
        let tau = self.times_s[n - 1];
        let phase_of = |t: usize| 1.0 - self.times_s[t] / tau;
        // Virtual points (phase, h_v) in increasing time, i.e. decreasing phase.
        let mut knots = vec![(1.0, start - self.shape(1.0))];
        let mut sorted = via_points.to_vec();
        sorted.sort_by_key(|v| v.0);
        for (i, (step, p)) in sorted.iter().enumerate() {
            if *step == 0 || *step >= n - 1 {
                return Err(Error::invalid(
                    "via-point step",
                    format!("{step} is not inside 1..={}", n - 2),
                ));
            }
            if i > 0 && sorted[i - 1].0 == *step {
                return Err(Error::invalid("via-points", format!("two at step {step}")));
            }
            let x = phase_of(*step);
            knots.push((x, p - self.shape(x)));
        }
        knots.push((0.0, goal - self.shape(0.0)));
        let mut segment = 0;
        Ok((0..n)
            .map(|t| {
                let x = phase_of(t);
                while segment + 2 < knots.len() && x < knots[segment + 1].0 {
                    segment += 1;
                }
                let (xa, ha) = knots[segment];
                let (xb, hb) = knots[segment + 1];
                let u = ((xa - x) / (xa - xb)).clamp(0.0, 1.0);
                ha + (hb - ha) * u + self.shape(x)
            })
            .collect())
    }
}

/// VMP behind the [`MotionGenerator`] seam. Output has no orientations.
#[derive(Debug, Clone, Copy, Default)]
pub struct VmpGenerator {
    /// Settings.
    pub config: VmpConfig,
}

impl MotionGenerator for VmpGenerator {
    fn name(&self) -> &str {
        "vmp"
    }

    fn supports_via_points(&self) -> bool {
        true
    }

    fn generate(&self, demonstration: &Trajectory, task: &Task) -> Result<Trajectory> {
        let vmp = Vmp::learn(demonstration, self.config)?;
        let vias: Vec<_> = task
            .via_points
            .iter()
            .map(|v| (v.step, v.position))
            .collect();
        let positions = vmp.generate(&task.start, &task.end, &vias)?;
        Trajectory::new(demonstration.times_s.clone(), positions, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_demonstration_has_no_shape_and_via_points_bend_h_linearly() {
        let n = 21;
        let demo = Trajectory::new(
            (0..n).map(|i| i as f64 * 0.1).collect(),
            (0..n)
                .map(|i| Vector3::new(i as f64 * 0.01, 0.0, 0.0))
                .collect(),
            None,
        )
        .unwrap();
        let vmp = Vmp::learn(&demo, VmpConfig::default()).unwrap();
        assert!(vmp.shape(0.5).norm() < 1e-12);
        let via = Vector3::new(0.1, 0.2, 0.0);
        let out = vmp
            .generate(
                &Vector3::zeros(),
                &Vector3::new(0.2, 0.0, 0.0),
                &[(10, via)],
            )
            .unwrap();
        // With f = 0 the trajectory is h: two straight pieces meeting at the via-point.
        assert!((out[5] - via * 0.5).norm() < 1e-12);
        assert!((out[10] - via).norm() < 1e-12);
    }
}
