//! The bounded damped-least-squares IK iteration (see the parent module for the method and the
//! notation): one solve from an initial guess, seeded restarts, and the warm-started trajectory IK.

use super::target::{
    HELD_STOP_MIN_SCORE, IkOptions, IkReport, IkStatus, IkTarget, TrajectoryIkReport,
};
use crate::robot::chain::Chain;
use crate::robot::kinematics::Kinematics;
use crate::{Error, Result};
use nalgebra::{Isometry3, SMatrix, SVector, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A joint closer than this to a bound (rad or m) counts as sitting on it.
const ON_BOUND: f64 = 1e-9;

/// Residual of the tool pose against a target.
#[derive(Debug, Clone, Copy)]
struct Residual {
    err: Vector6<f64>,
    position_m: f64,
    rotation_rad: f64,
}

impl Residual {
    fn of(target: &IkTarget, tool: &Isometry3<f64>) -> Self {
        let ep = target.translation() - tool.translation.vector;
        let (er, angle) = match target {
            IkTarget::Pose(pose) => rotation_vector(&(pose.rotation * tool.rotation.inverse())),
            IkTarget::Position(_) => (Vector3::zeros(), 0.0),
        };
        Residual {
            err: Vector6::new(ep.x, ep.y, ep.z, er.x, er.y, er.z),
            position_m: ep.norm(),
            rotation_rad: angle,
        }
    }

    fn squared(&self) -> f64 {
        self.err.norm_squared()
    }
}

/// Rotation vector (axis · angle, angle in [0, π]) of a unit quaternion, and the angle.
fn rotation_vector(q: &UnitQuaternion<f64>) -> (Vector3<f64>, f64) {
    let c = q.coords; // (x, y, z, w)
    let (v, w) = if c.w < 0.0 {
        (-c.xyz(), -c.w)
    } else {
        (c.xyz(), c.w)
    };
    let s = v.norm();
    let angle = 2.0 * s.atan2(w);
    if s < 1e-15 {
        (2.0 * v, angle)
    } else {
        (v * (angle / s), angle)
    }
}

/// A reusable IK solver for one chain and one set of options.
///
/// Make it once (it validates the options and allocates its buffers), then call
/// [`IkSolver::solve`] as often as needed.
#[derive(Debug, Clone)]
pub struct IkSolver<'a> {
    chain: &'a Chain,
    options: IkOptions,
    bounds: Vec<(f64, f64)>,
    /// Box that restarts sample from: the bounds, cut to one turn for (nearly) unlimited joints.
    sample_box: Vec<(f64, f64)>,
    kin: Kinematics,
    kin_trial: Kinematics,
    q: Vec<f64>,
    q_trial: Vec<f64>,
    q_best: Vec<f64>,
    dq: Vec<f64>,
    free: Vec<bool>,
    cols: Vec<Vector6<f64>>,
}

/// Initial damping bias λ_min (m², rad²), and the limits of the damping multiplier μ.
const LAMBDA_MIN: f64 = 1e-6;
const MU_MAX: f64 = 1e8;
/// An attempt ends after `STALL_STEPS` accepted steps in a row that each reduce ‖e‖² by less
/// than this fraction.
const STALL_IMPROVEMENT: f64 = 1e-4;
const STALL_STEPS: usize = 5;
/// Largest joint change of one step (rad or m): keeps a far target from flinging the arm.
const MAX_STEP: f64 = 0.5;

impl<'a> IkSolver<'a> {
    /// A solver for `chain` with `options`.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for non-positive or non-finite tolerances, a zero iteration budget,
    /// or a band that is reversed, NaN, or outside the hardware limits;
    /// [`Error::DimensionMismatch`] for a band of the wrong length.
    pub fn new(chain: &'a Chain, options: IkOptions) -> Result<Self> {
        for (what, v) in [
            ("position_tolerance_m", options.position_tolerance_m),
            ("rotation_tolerance_rad", options.rotation_tolerance_rad),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    format!("IK option {what}"),
                    format!("{v} is not a positive finite number"),
                ));
            }
        }
        if options.max_iterations == 0 {
            return Err(Error::invalid(
                "IK option max_iterations",
                "must be at least 1",
            ));
        }
        validate_held_stop(options.held_stop)?;
        let bounds = match &options.bounds {
            None => chain.limits().to_vec(),
            Some(band) => {
                validate_band(chain, band)?;
                band.clone()
            }
        };
        let sample_box = bounds.iter().map(|&b| sample_range(b)).collect();
        let n = chain.n_dofs();
        Ok(IkSolver {
            chain,
            options,
            bounds,
            sample_box,
            kin: Kinematics::new(chain),
            kin_trial: Kinematics::new(chain),
            q: vec![0.0; n],
            q_trial: vec![0.0; n],
            q_best: vec![0.0; n],
            dq: vec![0.0; n],
            free: vec![true; n],
            cols: vec![Vector6::zeros(); n],
        })
    }

    /// The bounds the solver keeps q in.
    pub fn bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }

    /// Replaces the per-dof band (as `IkOptions::bounds`) without reallocating the solver, e.g.
    /// one band per trajectory step (Algorithm 2's μ*_t ± 2σ*_t).
    ///
    /// # Errors
    /// As [`IkSolver::new`] for a band: wrong length, reversed or NaN, outside the hardware
    /// limits. On error the previous band is kept.
    pub fn set_bounds(&mut self, band: &[(f64, f64)]) -> Result<()> {
        validate_band(self.chain, band)?;
        for (d, &b) in band.iter().enumerate() {
            self.bounds[d] = b;
            self.sample_box[d] = sample_range(b);
        }
        Ok(())
    }

    /// Replaces [`IkOptions::held_stop`] without reallocating the solver (e.g. on for the solves
    /// within a band, off for their fallbacks to the hardware limits).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a share outside (0, 1) or NaN; the previous one is kept.
    pub fn set_held_stop(&mut self, held_stop: Option<f64>) -> Result<()> {
        validate_held_stop(held_stop)?;
        self.options.held_stop = held_stop;
        Ok(())
    }

    /// The options.
    pub fn options(&self) -> &IkOptions {
        &self.options
    }

    /// Solves for `target` from `initial` (clamped into the bounds first), then from up to
    /// `options.restarts` random starts if needed, and returns the best result.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] / [`Error::NotFinite`] for a bad `initial`;
    /// [`Error::NotFinite`] / [`Error::InvalidInput`] for a non-finite target or one whose
    /// quaternion is not unit. Not converging is a status, not an error.
    pub fn solve(&mut self, target: &IkTarget, initial: &[f64]) -> Result<IkReport> {
        target.validate("IK target")?;
        self.chain.validate_q(initial)?;
        Ok(self.solve_unchecked(target, initial))
    }

    /// IK for every target in order; step k starts from the solution of the last converged step
    /// (step 0 and steps before any success start from `initial`).
    ///
    /// # Errors
    /// As [`IkSolver::solve`]; the error names the first bad target.
    pub fn solve_trajectory(
        &mut self,
        targets: &[IkTarget],
        initial: &[f64],
    ) -> Result<TrajectoryIkReport> {
        self.chain.validate_q(initial)?;
        for (k, t) in targets.iter().enumerate() {
            t.validate(&format!("IK target of step {k}"))?;
        }
        let mut start = initial.to_vec();
        let mut steps = Vec::with_capacity(targets.len());
        for t in targets {
            let report = self.solve_unchecked(t, &start);
            if report.converged() {
                start.copy_from_slice(&report.q);
            }
            steps.push(report);
        }
        Ok(TrajectoryIkReport { steps })
    }

    fn solve_unchecked(&mut self, target: &IkTarget, initial: &[f64]) -> IkReport {
        let mut rng = ChaCha8Rng::seed_from_u64(self.options.seed);
        let mut iterations = 0;
        let mut best_score = f64::INFINITY;
        let mut restarts = 0;
        // Whether `self.kin` holds the kinematics of `q_best` (each attempt leaves those of its
        // final q in it), so the report's residuals need no extra forward kinematics.
        let mut kin_at_best = false;
        for attempt in 0..=self.options.restarts {
            if attempt == 0 {
                for (d, q) in self.q.iter_mut().enumerate() {
                    *q = initial[d].clamp(self.bounds[d].0, self.bounds[d].1);
                }
            } else {
                restarts = attempt;
                for (q, &(lo, hi)) in self.q.iter_mut().zip(&self.sample_box) {
                    *q = lo + (hi - lo) * rng.random::<f64>();
                }
            }
            let (res, used) = self.attempt(target);
            iterations += used;
            let score = self.score(&res);
            if score < best_score {
                best_score = score;
                self.q_best.copy_from_slice(&self.q);
                kin_at_best = true;
            } else {
                kin_at_best = false;
            }
            if score <= 1.0 {
                break;
            }
        }
        // The reported residuals are recomputed from the returned q (from its forward
        // kinematics, computed from exactly these values), never carried over.
        if !kin_at_best {
            self.chain.fk_into(&self.q_best, &mut self.kin);
        }
        let res = Residual::of(target, self.kin.tool());
        let bounds_active: Vec<usize> = (0..self.q_best.len())
            .filter(|&d| {
                let (lo, hi) = self.bounds[d];
                self.q_best[d] - lo <= ON_BOUND || hi - self.q_best[d] <= ON_BOUND
            })
            .collect();
        let status = if self.score(&res) <= 1.0 {
            IkStatus::Converged
        } else if bounds_active.is_empty() {
            IkStatus::NotConverged
        } else {
            IkStatus::BoundsActive
        };
        IkReport {
            q: self.q_best.clone(),
            status,
            bounds_active,
            position_error_m: res.position_m,
            rotation_error_rad: res.rotation_rad,
            iterations,
            restarts,
        }
    }

    /// Residual in units of the tolerances: ≤ 1 means converged.
    fn score(&self, res: &Residual) -> f64 {
        (res.position_m / self.options.position_tolerance_m)
            .max(res.rotation_rad / self.options.rotation_tolerance_rad)
    }

    /// One damped-least-squares descent from `self.q`; leaves the best q in `self.q` and its
    /// forward kinematics in `self.kin`.
    fn attempt(&mut self, target: &IkTarget) -> (Residual, usize) {
        self.chain.fk_into(&self.q, &mut self.kin);
        let mut res = Residual::of(target, self.kin.tool());
        let mut mu = 1.0;
        let mut stalled = 0;
        for it in 0..self.options.max_iterations {
            if self.score(&res) <= 1.0 {
                return (res, it);
            }
            self.fill_jacobian();
            let lambda = mu * (0.5 * res.squared() + LAMBDA_MIN);
            let ok = match target {
                IkTarget::Pose(_) => self.step::<6>(&res.err, lambda),
                IkTarget::Position(_) => self.step::<3>(&res.err, lambda),
            };
            if !ok {
                return (res, it + 1);
            }
            // Whether a bound held this step (the share of the score it may keep, if so).
            let held = self
                .options
                .held_stop
                .filter(|_| self.free.iter().any(|f| !f));
            for d in 0..self.q.len() {
                let (lo, hi) = self.bounds[d];
                self.q_trial[d] = (self.q[d] + self.dq[d]).clamp(lo, hi);
            }
            self.chain.fk_into(&self.q_trial, &mut self.kin_trial);
            let trial = Residual::of(target, self.kin_trial.tool());
            let accepted = trial.squared() < res.squared();
            if let Some(share) = held {
                // The score the step leaves (a rejected step leaves it as it was).
                let before = self.score(&res);
                let kept = if accepted { self.score(&trial) } else { before };
                if kept > HELD_STOP_MIN_SCORE && kept >= share * before {
                    if accepted {
                        std::mem::swap(&mut self.q, &mut self.q_trial);
                        std::mem::swap(&mut self.kin, &mut self.kin_trial);
                        return (trial, it + 1);
                    }
                    return (res, it + 1);
                }
            }
            if accepted {
                // A local minimum away from the target (out of reach, or held by the bounds)
                // shows as accepted steps that barely improve: give the budget to a restart.
                if trial.squared() > (1.0 - STALL_IMPROVEMENT) * res.squared() {
                    stalled += 1;
                    if stalled >= STALL_STEPS {
                        std::mem::swap(&mut self.q, &mut self.q_trial);
                        std::mem::swap(&mut self.kin, &mut self.kin_trial);
                        return (trial, it + 1);
                    }
                } else {
                    stalled = 0;
                }
                std::mem::swap(&mut self.q, &mut self.q_trial);
                std::mem::swap(&mut self.kin, &mut self.kin_trial);
                res = trial;
                mu = (mu * 0.5).max(1.0);
            } else {
                mu *= 10.0;
                if mu > MU_MAX {
                    return (res, it + 1);
                }
            }
        }
        (res, self.options.max_iterations)
    }

    /// Geometric tool Jacobian columns at `self.kin`.
    fn fill_jacobian(&mut self) {
        let p = self.kin.tool().translation.vector;
        let tool = self.kin.tool_frame;
        for (d, col) in self.cols.iter_mut().enumerate() {
            *col = if self.kin.dof_frames[d] > tool {
                Vector6::zeros()
            } else if self.kin.prismatic[d] {
                let a = self.kin.axes[d];
                Vector6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0)
            } else {
                let a = self.kin.axes[d];
                let v = a.cross(&(p - self.kin.origins[d]));
                Vector6::new(v.x, v.y, v.z, a.x, a.y, a.z)
            };
        }
    }

    /// Damped step on the first `R` residual rows into `self.dq`, freezing dofs on a bound that
    /// the step would push out. Returns false when no useful step exists.
    fn step<const R: usize>(&mut self, err: &Vector6<f64>, lambda: f64) -> bool {
        let e: SVector<f64, R> = err.fixed_rows::<R>(0).into_owned();
        self.free.iter_mut().for_each(|f| *f = true);
        for _pass in 0..=self.q.len() {
            let mut a = SMatrix::<f64, R, R>::identity() * lambda;
            for (col, _) in self.cols.iter().zip(&self.free).filter(|(_, f)| **f) {
                let c = col.fixed_rows::<R>(0);
                a += c * c.transpose();
            }
            let Some(chol) = a.cholesky() else {
                return false;
            };
            let y = chol.solve(&e);
            let mut newly_frozen = false;
            for d in 0..self.q.len() {
                if !self.free[d] {
                    self.dq[d] = 0.0;
                    continue;
                }
                let step = self.cols[d].fixed_rows::<R>(0).dot(&y);
                self.dq[d] = step;
                let (lo, hi) = self.bounds[d];
                let q = self.q[d];
                if (q - lo <= ON_BOUND && step < 0.0) || (hi - q <= ON_BOUND && step > 0.0) {
                    self.free[d] = false;
                    newly_frozen = true;
                }
            }
            if !newly_frozen {
                break;
            }
        }
        let largest = self.dq.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        if !largest.is_finite() || largest < 1e-14 {
            return false;
        }
        if largest > MAX_STEP {
            let s = MAX_STEP / largest;
            self.dq.iter_mut().for_each(|v| *v *= s);
        }
        true
    }
}

/// A per-dof band must have one (lo, hi) per dof, lo ≤ hi, no NaN, within the hardware limits.
fn validate_band(chain: &Chain, band: &[(f64, f64)]) -> Result<()> {
    let hardware = chain.limits();
    if band.len() != hardware.len() {
        return Err(Error::DimensionMismatch {
            what: "IK joint band".into(),
            expected: hardware.len(),
            found: band.len(),
        });
    }
    // The names only for an error: the online stage sets a band at every step.
    let what = |d: usize| format!("IK band of joint {}", chain.dof_names()[d]);
    for (d, (&(lo, hi), &(hw_lo, hw_hi))) in band.iter().zip(hardware).enumerate() {
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return Err(Error::invalid(
                what(d),
                format!("[{lo}, {hi}] is reversed or NaN; give lo <= hi"),
            ));
        }
        if lo < hw_lo || hi > hw_hi {
            return Err(Error::invalid(
                what(d),
                format!(
                    "[{lo}, {hi}] is outside the hardware limits [{hw_lo}, {hw_hi}]; \
                     a band may only tighten them"
                ),
            ));
        }
    }
    Ok(())
}

/// [`IkOptions::held_stop`] must be a share in (0, 1).
fn validate_held_stop(held_stop: Option<f64>) -> Result<()> {
    match held_stop {
        Some(s) if !(s > 0.0 && s < 1.0) => Err(Error::invalid(
            "IK option held_stop",
            format!("{s} is not a share in (0, 1)"),
        )),
        _ => Ok(()),
    }
}

/// Where restarts sample a dof: its bounds, cut to one turn around 0 when they span more (joints
/// of ±2π or continuous joints gain nothing from a second turn).
fn sample_range((lo, hi): (f64, f64)) -> (f64, f64) {
    use std::f64::consts::PI;
    let (lo, hi) = match (lo.is_finite(), hi.is_finite()) {
        (true, true) => (lo, hi),
        (true, false) => (lo, lo + 2.0 * PI),
        (false, true) => (hi - 2.0 * PI, hi),
        (false, false) => (-PI, PI),
    };
    let (clo, chi) = (lo.max(-PI), hi.min(PI));
    if chi - clo >= PI {
        (clo, chi)
    } else {
        (lo, hi)
    }
}

impl Chain {
    /// IK of one target with `options` (builds an [`IkSolver`]; reuse one for many solves).
    ///
    /// # Errors
    /// As [`IkSolver::new`] and [`IkSolver::solve`].
    pub fn ik(&self, target: &IkTarget, initial: &[f64], options: IkOptions) -> Result<IkReport> {
        IkSolver::new(self, options)?.solve(target, initial)
    }

    /// Trajectory IK with `options` (see [`IkSolver::solve_trajectory`]).
    ///
    /// # Errors
    /// As [`IkSolver::new`] and [`IkSolver::solve_trajectory`].
    pub fn ik_trajectory(
        &self,
        targets: &[IkTarget],
        initial: &[f64],
        options: IkOptions,
    ) -> Result<TrajectoryIkReport> {
        IkSolver::new(self, options)?.solve_trajectory(targets, initial)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::xarm7_gripper;

    #[test]
    fn rotation_vector_is_the_shortest_rotation() {
        let axis = Vector3::new(1.0, 2.0, -0.5).normalize();
        for angle in [0.0, 1e-9, 0.3, 3.0] {
            let q = UnitQuaternion::from_scaled_axis(axis * angle);
            for q in [q, UnitQuaternion::new_unchecked(-q.into_inner())] {
                let (v, a) = rotation_vector(&q);
                assert!((a - angle).abs() < 1e-12, "{a} vs {angle}");
                assert!((v - axis * angle).norm() < 1e-12, "{v}");
            }
        }
    }

    #[test]
    fn solves_a_nearby_pose_and_reports_true_residuals() {
        let chain = xarm7_gripper();
        let q_true = [0.2, -0.3, 0.1, 1.0, -0.2, 1.2, 0.4];
        let pose = *chain.fk(&q_true).unwrap().tool();
        let initial = [0.0, -0.2, 0.0, 0.9, 0.0, 1.1, 0.0];
        let r = chain
            .ik(&IkTarget::Pose(pose), &initial, IkOptions::default())
            .unwrap();
        assert_eq!(r.status, IkStatus::Converged, "{r:?}");
        let tool = *chain.fk(&r.q).unwrap().tool();
        let dp = (tool.translation.vector - pose.translation.vector).norm();
        assert!(
            (dp - r.position_error_m).abs() < 1e-15 && dp <= 1e-5,
            "{r:?}"
        );
        assert!(r.rotation_error_rad <= 1e-4, "{r:?}");
    }

    #[test]
    fn sample_ranges_stay_within_bounds() {
        use std::f64::consts::PI;
        for b in [
            (-2.0 * PI, 2.0 * PI),
            (f64::NEG_INFINITY, f64::INFINITY),
            (4.0, 5.0),
            (4.0, f64::INFINITY),
            (f64::NEG_INFINITY, -4.0),
            (-0.19, 3.9),
        ] {
            let (lo, hi) = sample_range(b);
            assert!(lo >= b.0 && hi <= b.1 && lo < hi, "{b:?} -> {lo}, {hi}");
        }
    }
}
