//! STOMP (Kalakrishnan, Chitta, Theodorou, Pastor, Schaal, ICRA 2011): stochastic trajectory
//! optimisation in joint space with the ground-truth check's capsule model
//! (`../shared/notes/baselines.md`).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | N | `n_steps − 2` | free (interior) steps; the first and last are q_start and q_goal |
//! | θ | `theta` | N × n_dofs interior joint positions (rad), rows are time |
//! | A | | N × N finite-difference acceleration matrix (rows 1, −2, 1) |
//! | R | `r` | AᵀA |
//! | ε_k | `noise` | rollout k's noise, per dof ~ N(0, R⁻¹) scaled to a largest std of σ |
//! | S_k,i | `costs` | state cost of rollout k at step i |
//! | P_k,i | `p` | exp(−h (S_k,i − min_k S_i)/(max_k S_i − min_k S_i)), normalised over k |
//! | M | `m` | R⁻¹ with each column scaled so that its largest element is 1/N |
//! | σ | `StompConfig::noise_std_rad` | noise scale, decayed by `noise_decay` per iteration |
//!
//! State cost of a step: for every (moving link, obstacle) pair,
//! max(ε + margin − d, 0) · |ẋ| with d the link's capsule clearance and ẋ the link frame's speed
//! (m per step, central difference); the same for every self-collision pair (bound ε) and for the
//! tool point against every wall; plus a joint-limit cost w_lim · Σ_k excess_k. One iteration:
//! K rollouts θ + ε_k, their per-step costs, the probabilities P, δθ̃_i = Σ_k P_k,i ε_k,i,
//! θ ← clamp(θ + M δθ̃) within the joint limits. The trajectory is then tested densely by the
//! validity checker (the planner's own judgment; success is the ground-truth check's). It stops
//! `iterations_after_valid` iterations after the first valid trajectory (status Solved), at the
//! iteration budget (Failed) or the time budget (Timeout); in the last two cases the last
//! trajectory is still returned, for the check to judge.

use crate::planner::{MotionPlanner, PlanClock, PlanReport, PlanStatus, PlanningProblem};
use crate::{Error, Result};
use nalgebra::{DMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use tcpromp::check::validity::ValidityChecker;
use tcpromp::geometry::{ArmClearance, ClearanceModel, SelfClearance};
use tcpromp::robot::Kinematics;
use tcpromp::trajectory::JointTrajectory;

/// STOMP settings. The defaults (K = 40 rollouts, ≤ 200 iterations) are twice the reference
/// implementation's test (20 rollouts, 40 iterations): with 20 rollouts 6 of 200 seeds ended
/// without a valid trajectory on the single-obstacle scene with an unbounded bottle (the same with
/// 1000 iterations), with 40 none did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StompConfig {
    /// Steps of the trajectory, start and goal included (≥ 4).
    pub n_steps: usize,
    /// Noisy rollouts per iteration K.
    pub n_rollouts: usize,
    /// Iteration budget.
    pub max_iterations: usize,
    /// Time budget (s).
    pub time_budget_s: f64,
    /// Largest noise standard deviation σ per joint at the first iteration (rad).
    pub noise_std_rad: f64,
    /// Factor applied to σ after every iteration.
    pub noise_decay: f64,
    /// Smallest σ (rad).
    pub min_noise_std_rad: f64,
    /// Sensitivity h of the exponentiated cost.
    pub sensitivity: f64,
    /// Clearance ε below which obstacle and self-collision costs start (m).
    pub clearance_m: f64,
    /// Weight of the joint-limit excess (per rad).
    pub joint_limit_weight: f64,
    /// Iterations to continue after the first valid trajectory (0: stop there).
    pub iterations_after_valid: usize,
    /// Validity test resolution between steps (rad, as RRT-Connect's δ): a step is tested at a
    /// multiple of the check's sub-steps, with spacing ≤ this, so the planner's own test
    /// includes every configuration the ground-truth check samples.
    pub resolution_rad: f64,
    /// Fraction of each joint's velocity limit the uniform time grid allows.
    pub velocity_scale: f64,
}

impl Default for StompConfig {
    fn default() -> Self {
        StompConfig {
            n_steps: 50,
            n_rollouts: 40,
            max_iterations: 200,
            time_budget_s: 5.0,
            noise_std_rad: 0.4,
            noise_decay: 0.97,
            min_noise_std_rad: 0.05,
            sensitivity: 10.0,
            clearance_m: 0.05,
            joint_limit_weight: 10.0,
            iterations_after_valid: 0,
            resolution_rad: 0.01,
            velocity_scale: 0.5,
        }
    }
}

impl StompConfig {
    fn validate(&self) -> Result<()> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        let ok = self.n_steps >= 4
            && self.n_steps <= tcpromp::trajectory::MAX_N_STEPS
            && self.n_rollouts >= 2
            && pos(self.noise_std_rad)
            && pos(self.noise_decay)
            && self.min_noise_std_rad >= 0.0
            && pos(self.sensitivity)
            && self.clearance_m >= 0.0
            && self.joint_limit_weight >= 0.0
            && pos(self.resolution_rad)
            && pos(self.velocity_scale)
            && self.time_budget_s >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidInput {
                what: "STOMP settings".into(),
                reason: "need n_steps ≥ 4, n_rollouts ≥ 2, positive noise, decay, sensitivity, \
                         resolution and velocity scale, non-negative clearance, weight and budget"
                    .into(),
            })
        }
    }
}

/// STOMP behind [`MotionPlanner`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stomp {
    /// Settings.
    pub config: StompConfig,
}

/// The state-cost evaluator of one problem (buffers reused across rollouts).
struct CostModel<'a> {
    problem: &'a PlanningProblem,
    config: &'a StompConfig,
    arm: ArmClearance,
    selfc: SelfClearance,
    kin: Kinematics,
    /// Per step, per link frame: world origin (m).
    origins: Vec<Vector3<f64>>,
    /// Per step: (link, obstacle) clearance values and self-collision values.
    arm_values: Vec<f64>,
    self_values: Vec<f64>,
    wall_excess: Vec<f64>,
    limit_excess: Vec<f64>,
    arm_bounds: Vec<f64>,
    self_bounds: Vec<f64>,
    link_frames: Vec<usize>,
}

impl<'a> CostModel<'a> {
    fn new(problem: &'a PlanningProblem, config: &'a StompConfig) -> Result<Self> {
        let arm = ArmClearance::new(problem.geometry.clone(), problem.obstacles.clone())?;
        let selfc = SelfClearance::new(problem.geometry.clone());
        let n = config.n_steps;
        let n_links = problem.geometry.links.len();
        let bound = config.clearance_m + problem.settings.clearance_margin_m;
        Ok(CostModel {
            arm_bounds: vec![bound; arm.n_pairs()],
            self_bounds: vec![config.clearance_m; selfc.n_pairs()],
            arm_values: vec![0.0; n * arm.n_pairs()],
            self_values: vec![0.0; n * selfc.n_pairs()],
            wall_excess: vec![0.0; n],
            limit_excess: vec![0.0; n],
            origins: vec![Vector3::zeros(); n * n_links],
            link_frames: problem.geometry.links.iter().map(|l| l.frame).collect(),
            kin: Kinematics::new(&problem.chain),
            arm,
            selfc,
            problem,
            config,
        })
    }

    /// Per-step state costs of the full trajectory `q` (n_steps × n_dofs, row-major) into
    /// `costs` (length n_steps − 2, the interior steps).
    fn costs(&mut self, q: &[f64], costs: &mut [f64]) {
        let n = self.config.n_steps;
        let n_dofs = self.problem.chain.n_dofs();
        let (n_arm, n_self) = (self.arm.n_pairs(), self.selfc.n_pairs());
        let n_links = self.link_frames.len();
        let limits = self.problem.chain.limits();
        for i in 1..n - 1 {
            let qi = &q[i * n_dofs..(i + 1) * n_dofs];
            self.limit_excess[i] = qi
                .iter()
                .zip(limits)
                .map(|(&v, &(lo, hi))| (lo - v).max(v - hi).max(0.0))
                .sum();
            self.problem.chain.fk_into(qi, &mut self.kin);
            for (l, &f) in self.link_frames.iter().enumerate() {
                self.origins[i * n_links + l] = self.kin.frames[f].translation.vector;
            }
            let tool = self.kin.tool().translation.vector;
            self.wall_excess[i] = self
                .problem
                .walls
                .iter()
                .map(|w| (self.config.clearance_m - w.clearance_of_point(&tool)).max(0.0))
                .sum();
            self.arm.clearances_below(
                &self.kin,
                &self.arm_bounds,
                &mut self.arm_values[i * n_arm..(i + 1) * n_arm],
            );
            self.selfc.clearances_below(
                &self.kin,
                &self.self_bounds,
                &mut self.self_values[i * n_self..(i + 1) * n_self],
            );
        }
        // The fixed ends' link origins, for the speeds of steps 1 and n − 2.
        for i in [0, n - 1] {
            self.problem
                .chain
                .fk_into(&q[i * n_dofs..(i + 1) * n_dofs], &mut self.kin);
            for (l, &f) in self.link_frames.iter().enumerate() {
                self.origins[i * n_links + l] = self.kin.frames[f].translation.vector;
            }
        }
        let n_obs = self.problem.obstacles.len();
        let bound = self.arm_bounds.first().copied().unwrap_or(0.0);
        let geometry_links = self.arm.links().to_vec();
        for i in 1..n - 1 {
            let speed = |l: usize| {
                0.5 * (self.origins[(i + 1) * n_links + l] - self.origins[(i - 1) * n_links + l])
                    .norm()
            };
            let mut c = 0.0;
            for (slot, &l) in geometry_links.iter().enumerate() {
                let v = speed(l);
                for m in 0..n_obs {
                    let d = self.arm_values[i * n_arm + slot * n_obs + m];
                    c += (bound - d).max(0.0) * v;
                }
            }
            for (p, &(a, b)) in self.problem.geometry.self_pairs.iter().enumerate() {
                let d = self.self_values[i * n_self + p];
                c += (self.config.clearance_m - d).max(0.0) * 0.5 * (speed(a) + speed(b));
            }
            let tool_speed = speed(n_links - 1);
            c += self.wall_excess[i] * tool_speed.max(1e-3);
            c += self.config.joint_limit_weight * self.limit_excess[i];
            costs[i - 1] = c;
        }
    }
}

/// The N × N second-difference matrix A (rows 1, −2, 1; the fixed ends drop out).
fn acceleration_matrix(n: usize) -> DMatrix<f64> {
    let mut a = DMatrix::zeros(n, n);
    for i in 0..n {
        a[(i, i)] = -2.0;
        if i > 0 {
            a[(i, i - 1)] = 1.0;
        }
        if i + 1 < n {
            a[(i, i + 1)] = 1.0;
        }
    }
    a
}

impl MotionPlanner for Stomp {
    fn name(&self) -> &str {
        "stomp"
    }

    /// # Errors
    /// [`Error::InvalidInput`] for invalid settings; [`Error::Core`] for configurations that do
    /// not fit the chain.
    fn plan(&self, problem: &PlanningProblem, seed: u64) -> Result<PlanReport> {
        let clock = PlanClock::start("stomp");
        let config = &self.config;
        config.validate()?;
        let chain = &problem.chain;
        let mut checker: ValidityChecker = problem.checked_validity_checker()?;
        if let Some((status, message)) = problem.invalid_end(&mut checker) {
            return Ok(clock.report(status, None, 0, checker.n_checks(), message));
        }
        let n_dofs = chain.n_dofs();
        let n_steps = config.n_steps;
        let n_free = n_steps - 2;
        let a = acceleration_matrix(n_free);
        let r = a.transpose() * &a;
        let chol = r.clone().cholesky().ok_or_else(|| Error::InvalidInput {
            what: "STOMP".into(),
            reason: "the finite-difference matrix R = AᵀA is not positive definite".into(),
        })?;
        let r_inv = chol.inverse();
        // ε = L⁻ᵀ z has covariance R⁻¹; scale its largest standard deviation to 1.
        let l_inv_t = chol
            .l()
            .solve_lower_triangular(&DMatrix::identity(n_free, n_free))
            .expect("a Cholesky factor is invertible")
            .transpose();
        let max_var = (0..n_free).map(|i| r_inv[(i, i)]).fold(0.0, f64::max);
        let noise_map = l_inv_t / max_var.sqrt();
        let mut m = r_inv;
        for mut col in m.column_iter_mut() {
            let mx = col.max();
            col /= mx * n_free as f64;
        }
        let limits = chain.limits().to_vec();
        // Full trajectory, row-major n_steps × n_dofs; the interior rows are θ.
        let mut q = vec![0.0; n_steps * n_dofs];
        for i in 0..n_steps {
            let s = i as f64 / (n_steps - 1) as f64;
            for k in 0..n_dofs {
                q[i * n_dofs + k] =
                    problem.q_start[k] + s * (problem.q_goal[k] - problem.q_start[k]);
            }
        }
        let mut model = CostModel::new(problem, config)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let k_roll = config.n_rollouts;
        let mut noise = vec![0.0; k_roll * n_free * n_dofs];
        let mut costs = vec![0.0; k_roll * n_free];
        let mut rollout = q.clone();
        let mut z = nalgebra::DVector::zeros(n_free);
        let mut sigma = config.noise_std_rad;
        let mut valid_since: Option<usize> = None;
        let mut iterations = 0;
        let n_sub = problem.settings.sub_steps.max(1);
        let valid = |q: &[f64], checker: &mut ValidityChecker| {
            (0..n_steps - 1).all(|i| {
                let (a, b) = (
                    &q[i * n_dofs..(i + 1) * n_dofs],
                    &q[(i + 1) * n_dofs..(i + 2) * n_dofs],
                );
                let per_sub =
                    ValidityChecker::n_intervals(a, b, n_sub as f64 * config.resolution_rad);
                checker
                    .motion_violation_intervals(a, b, n_sub * per_sub)
                    .is_none()
            })
        };
        let mut status = PlanStatus::Failed;
        if valid(&q, &mut checker) {
            valid_since = Some(0);
        }
        loop {
            if let Some(v) = valid_since {
                if iterations >= v + config.iterations_after_valid {
                    status = PlanStatus::Solved;
                    break;
                }
            }
            if iterations >= config.max_iterations {
                break;
            }
            if clock.elapsed_s() > config.time_budget_s {
                status = PlanStatus::Timeout;
                break;
            }
            iterations += 1;
            for k in 0..k_roll {
                for d in 0..n_dofs {
                    for zi in z.iter_mut() {
                        *zi = rng.sample(StandardNormal);
                    }
                    let e = &noise_map * &z;
                    for i in 0..n_free {
                        noise[(k * n_free + i) * n_dofs + d] = sigma * e[i];
                    }
                }
                rollout.copy_from_slice(&q);
                for i in 0..n_free {
                    for d in 0..n_dofs {
                        rollout[(i + 1) * n_dofs + d] += noise[(k * n_free + i) * n_dofs + d];
                    }
                }
                model.costs(&rollout, &mut costs[k * n_free..(k + 1) * n_free]);
            }
            // Per-step probabilities and the raw update δθ̃.
            let mut delta = DMatrix::zeros(n_free, n_dofs);
            for i in 0..n_free {
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for k in 0..k_roll {
                    lo = lo.min(costs[k * n_free + i]);
                    hi = hi.max(costs[k * n_free + i]);
                }
                let span = hi - lo;
                let mut weights = vec![1.0; k_roll];
                if span > 1e-12 * hi.abs().max(1e-300) {
                    for (k, w) in weights.iter_mut().enumerate() {
                        *w = (-config.sensitivity * (costs[k * n_free + i] - lo) / span).exp();
                    }
                }
                let total: f64 = weights.iter().sum();
                for (k, w) in weights.iter().enumerate() {
                    for d in 0..n_dofs {
                        delta[(i, d)] += w / total * noise[(k * n_free + i) * n_dofs + d];
                    }
                }
            }
            let smoothed = &m * delta;
            for i in 0..n_free {
                for d in 0..n_dofs {
                    let v = &mut q[(i + 1) * n_dofs + d];
                    *v = (*v + smoothed[(i, d)]).clamp(limits[d].0, limits[d].1);
                }
            }
            sigma = (sigma * config.noise_decay).max(config.min_noise_std_rad);
            if valid_since.is_none() && valid(&q, &mut checker) {
                valid_since = Some(iterations);
            }
        }
        // Uniform time grid within the scaled velocity limits.
        let mut dt: f64 = 1e-3;
        for (k, j) in chain.dof_joints().enumerate() {
            let v = if j.max_velocity.is_finite() && j.max_velocity > 0.0 {
                j.max_velocity
            } else {
                1.0
            } * config.velocity_scale;
            for i in 0..n_steps - 1 {
                dt = dt.max((q[(i + 1) * n_dofs + k] - q[i * n_dofs + k]).abs() / v);
            }
        }
        let times: Vec<f64> = (0..n_steps).map(|i| i as f64 * dt).collect();
        let trajectory = JointTrajectory::new(times, DMatrix::from_row_slice(n_steps, n_dofs, &q))?;
        let n = checker.n_checks();
        let msg = match status {
            PlanStatus::Solved => {
                format!("valid after {} iterations", valid_since.unwrap_or_default())
            }
            PlanStatus::Timeout => format!("time budget {} s ran out", config.time_budget_s),
            _ => format!(
                "iteration budget {} ran out without a valid trajectory",
                config.max_iterations
            ),
        };
        Ok(clock.report(status, Some(trajectory), iterations, n, msg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_covariance_r_inverse_largest_in_the_middle() {
        let n = 8;
        let a = acceleration_matrix(n);
        let r = a.transpose() * &a;
        let chol = r.clone().cholesky().unwrap();
        let l_inv_t = chol
            .l()
            .solve_lower_triangular(&DMatrix::identity(n, n))
            .unwrap()
            .transpose();
        let cov = &l_inv_t * l_inv_t.transpose();
        assert!((cov - chol.inverse()).abs().max() < 1e-10);
        // R⁻¹ of the second difference is largest in the middle: the noise leaves the ends.
        let r_inv = chol.inverse();
        assert!(r_inv[(n / 2, n / 2)] > 3.0 * r_inv[(0, 0)]);
    }
}
