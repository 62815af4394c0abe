//! What inverse kinematics is asked and what it answers: the target, the options, the status and
//! the reports (see the parent module for the method and the notation).

use crate::{Error, Result};
use nalgebra::{Isometry3, Vector3};

/// Largest deviation of a target quaternion's norm from 1 that is accepted (it is then
/// normalised): the one input rule of [`crate::io::UNIT_QUATERNION_TOLERANCE`].
pub use crate::io::UNIT_QUATERNION_TOLERANCE;

/// How far the norm of a target's `UnitQuaternion` (built unchecked by a caller) may be from 1.
const UNCHECKED_NORM_TOLERANCE: f64 = 1e-6;

/// A uniform random IK start within the joint `limits`, each clipped to ±π (a revolute joint's
/// turn; prismatic limits are far inside it).
pub fn random_start(limits: &[(f64, f64)], rng: &mut impl rand::Rng) -> Vec<f64> {
    limits
        .iter()
        .map(|&(lo, hi)| {
            let (lo, hi) = (lo.max(-std::f64::consts::PI), hi.min(std::f64::consts::PI));
            lo + (hi - lo) * rng.random::<f64>()
        })
        .collect()
}

/// What the tool must reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkTarget {
    /// Tool position and orientation (6-D).
    Pose(Isometry3<f64>),
    /// Tool position only (3-D); the orientation is free.
    Position(Vector3<f64>),
}

impl IkTarget {
    /// A pose target from a position (m) and a quaternion written `qw, qx, qy, qz`.
    ///
    /// # Errors
    /// [`Error::NotFinite`] for NaN or infinite values; [`Error::InvalidInput`] when the
    /// quaternion's norm differs from 1 by more than [`UNIT_QUATERNION_TOLERANCE`].
    pub fn pose_wxyz(position: [f64; 3], quaternion_wxyz: [f64; 4]) -> Result<Self> {
        crate::error::ensure_finite("target position", &position)?;
        crate::error::ensure_finite("target quaternion (w, x, y, z)", &quaternion_wxyz)?;
        let rotation = crate::io::unit_quaternion(quaternion_wxyz).map_err(|norm| {
            Error::invalid(
                "target quaternion (w, x, y, z)",
                format!(
                    "its norm is {norm}, not 1 (within {UNIT_QUATERNION_TOLERANCE}); give a \
                         unit quaternion"
                ),
            )
        })?;
        Ok(IkTarget::Pose(Isometry3::from_parts(
            Vector3::from(position).into(),
            rotation,
        )))
    }

    /// One target per sample of a tool trajectory: its poses, or its positions when
    /// `position_only` or when it has no orientations (what `tcpromp ik-path` and Python's
    /// `ik_path` solve).
    ///
    /// # Errors
    /// As [`IkTarget::pose_wxyz`] and [`IkTarget::position`].
    pub fn along(tool: &crate::demo::Trajectory, position_only: bool) -> Result<Vec<IkTarget>> {
        tool.positions
            .iter()
            .enumerate()
            .map(|(i, p)| match (&tool.orientations, position_only) {
                (Some(o), false) => {
                    let q = &o[i];
                    IkTarget::pose_wxyz([p.x, p.y, p.z], [q.w, q.i, q.j, q.k])
                }
                _ => IkTarget::position([p.x, p.y, p.z]),
            })
            .collect()
    }

    /// A position-only target (m).
    ///
    /// # Errors
    /// [`Error::NotFinite`] for NaN or infinite values.
    pub fn position(position: [f64; 3]) -> Result<Self> {
        crate::error::ensure_finite("target position", &position)?;
        Ok(IkTarget::Position(Vector3::from(position)))
    }

    /// The target position.
    pub fn translation(&self) -> Vector3<f64> {
        match self {
            IkTarget::Pose(p) => p.translation.vector,
            IkTarget::Position(p) => *p,
        }
    }

    pub(super) fn validate(&self, what: &str) -> Result<()> {
        // The names are formatted only for an error: the online stage validates every step's
        // target, and formatting them all was 5 % of its IK.
        let finite = |part: &str, values: &[f64]| {
            if values.iter().all(|v| v.is_finite()) {
                Ok(())
            } else {
                crate::error::ensure_finite(&format!("{what} {part}"), values)
            }
        };
        finite("position", self.translation().as_slice())?;
        if let IkTarget::Pose(pose) = self {
            let c = pose.rotation.coords;
            finite("quaternion", c.as_slice())?;
            // A `UnitQuaternion` built unchecked must really be unit: input quaternions are
            // normalised by `pose_wxyz`, so this is a programming error, not a rounding one.
            if (c.norm() - 1.0).abs() > UNCHECKED_NORM_TOLERANCE {
                return Err(Error::invalid(
                    format!("{what} quaternion"),
                    format!("its norm is {}, not 1", c.norm()),
                ));
            }
        }
        Ok(())
    }
}

/// Settings of [`IkSolver`](super::IkSolver).
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Position tolerance (m); default 1e-5 (0.01 mm).
    pub position_tolerance_m: f64,
    /// Rotation tolerance (rad, angle of R* Rᵀ); default 1e-4 (0.1 mrad).
    pub rotation_tolerance_rad: f64,
    /// Iteration budget of one attempt (the initial guess and every restart); default 100.
    pub max_iterations: usize,
    /// Random restarts after a failed first attempt, uniform within the bounds; default 0.
    pub restarts: usize,
    /// Seed of the restart generator (each solve starts from this seed: results are reproducible).
    pub seed: u64,
    /// Per-dof [lo, hi] band; `None` means the hardware limits. Must lie within the hardware limits.
    pub bounds: Option<Vec<(f64, f64)>>,
    /// Ends an attempt as soon as a step held by a bound (some dof frozen on it) keeps more than
    /// this share of the score (the residual in units of the tolerances, 1 = converged), while
    /// the score is still above [`HELD_STOP_MIN_SCORE`]: the target is out of reach inside the
    /// bounds. In (0, 1); `None` (default): only the stall rule and the budget end an attempt.
    pub held_stop: Option<f64>,
}

/// The score (residual in units of the tolerances) above which [`IkOptions::held_stop`] applies:
/// near its target a converging solve is checked by its tolerances and the stall rule alone.
pub const HELD_STOP_MIN_SCORE: f64 = 10.0;

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            position_tolerance_m: 1e-5,
            rotation_tolerance_rad: 1e-4,
            max_iterations: 100,
            restarts: 0,
            seed: 0,
            bounds: None,
            held_stop: None,
        }
    }
}

/// How an IK solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IkStatus {
    /// Residuals within both tolerances.
    Converged,
    /// The budget (iterations and restarts) ran out; the residuals say how far the best `q` is.
    NotConverged,
    /// Not converged, and the best `q` holds at least one dof on a bound: the bounds (hardware
    /// limits or the caller's band) likely keep the target out of reach.
    BoundsActive,
}

/// The result of one IK solve. `q` is within the bounds; the residuals are those of `q`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IkReport {
    /// The best joint vector found.
    pub q: Vec<f64>,
    /// How the solve ended.
    pub status: IkStatus,
    /// Dofs (indices) that sit on a bound at `q`.
    pub bounds_active: Vec<usize>,
    /// ‖p* − p(q)‖ (m).
    pub position_error_m: f64,
    /// Angle of R* R(q)ᵀ (rad); 0 for a position-only target.
    pub rotation_error_rad: f64,
    /// Iterations over all attempts.
    pub iterations: usize,
    /// Random restarts used (0 when the initial guess converged).
    pub restarts: usize,
}

impl IkReport {
    /// Whether the solve converged.
    pub fn converged(&self) -> bool {
        self.status == IkStatus::Converged
    }
}

/// The result of a trajectory IK: one report per target.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrajectoryIkReport {
    /// Per-step reports, in target order.
    pub steps: Vec<IkReport>,
}

impl TrajectoryIkReport {
    /// Whether every step converged.
    pub fn all_converged(&self) -> bool {
        self.steps.iter().all(IkReport::converged)
    }

    /// Indices of the steps that did not converge.
    pub fn failed_steps(&self) -> Vec<usize> {
        (0..self.steps.len())
            .filter(|&i| !self.steps[i].converged())
            .collect()
    }

    /// Why the trajectory IK failed: how many and which steps did not converge, and the first
    /// one's status and errors. `None` when every step converged.
    pub fn failure(&self) -> Option<String> {
        let failed = self.failed_steps();
        let &first = failed.first()?;
        let s = &self.steps[first];
        let list: Vec<String> = failed.iter().map(|i| i.to_string()).collect();
        Some(format!(
            "{} of {} steps did not converge (steps {}; step {first}: {:?}, position error \
             {:.6} m, rotation error {:.6} rad)",
            failed.len(),
            self.steps.len(),
            list.join(", "),
            s.status,
            s.position_error_m,
            s.rotation_error_rad
        ))
    }

    /// The joint positions, one row per step, `n_dofs` columns.
    pub fn joint_matrix(&self, n_dofs: usize) -> nalgebra::DMatrix<f64> {
        let values: Vec<f64> = self
            .steps
            .iter()
            .flat_map(|s| s.q.iter().copied())
            .collect();
        nalgebra::DMatrix::from_row_slice(self.steps.len(), n_dofs, &values)
    }

    /// Largest change of any joint between consecutive steps (rad or m).
    pub fn max_joint_step(&self) -> f64 {
        self.steps
            .windows(2)
            .flat_map(|w| w[0].q.iter().zip(&w[1].q).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f64::max)
    }
}
