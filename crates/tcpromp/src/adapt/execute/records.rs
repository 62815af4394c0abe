//! The records of an execution: how the mode of an attempt is chosen, and what each segment and
//! the whole execution report.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | success number | [`ExecutionSegment::success_number`] | feature steps whose bounded IK converged |
//! | threshold | [`ExecutionSegment::threshold`] | accept when success number ≥ threshold |

use crate::check::CheckReport;
use crate::demo::Mode;
use crate::trajectory::JointTrajectory;
use serde::Serialize;

/// How the online stage picks the mode of each attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeChoice {
    /// The paper's reading: every attempt samples a non-excluded mode uniformly, independently
    /// per segment.
    Uniform,
    /// Mode consistency and cost (default): the modes of a segment are tried in blocks of
    /// [`MODE_BLOCK_ATTEMPTS`] attempts, in the order (1) the mode the previous segment
    /// executed, when it is usable here; (2) the others by how many segments can use them (more
    /// first: a mode every segment offers lets the whole movement keep one side), then by their
    /// expected cost ([`ModePlan::expected_cost`](crate::adapt::plan::ModePlan::expected_cost), lower first). Via-points are
    /// still sampled from the mode's Gaussian, and the order wraps around until the resample
    /// budget is spent.
    #[default]
    Efficient,
}

/// Attempts given to one mode in a row under [`ModeChoice::Efficient`] before the next mode.
pub const MODE_BLOCK_ATTEMPTS: usize = 8;

/// A mode excluded from a segment, with its reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Exclusion {
    /// The mode.
    pub mode: Mode,
    /// Why.
    pub reason: String,
}

/// How one segment of one execution went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExecutionSegment {
    /// The accepted mode (`None`: no attempt was accepted).
    pub mode: Option<Mode>,
    /// The accepted sampled via-point (m).
    pub via_point: Option<[f64; 3]>,
    /// Feature steps of the accepted mode.
    pub feature_steps: usize,
    /// The threshold the accepted attempt applied (the mode's own, or 0 for a non-separable
    /// mode after half the resample budget).
    pub threshold: Option<usize>,
    /// The accepted attempt's success number.
    pub success_number: Option<usize>,
    /// Attempts before the accepted one (all attempts when none was accepted).
    pub resamples: usize,
    /// Attempts below the threshold (including those whose IK stopped as soon as the threshold
    /// was out of reach, before a step without any joint solution could be met).
    pub below_threshold: usize,
    /// Attempts with no joint solution at some step.
    pub ik_failures: usize,
    /// Attempts that reached the threshold.
    pub threshold_accepts: usize,
    /// Of those, the ones the ground-truth check rejected.
    pub threshold_false_accepts: usize,
    /// Modes the plan excludes for this segment.
    pub excluded_modes: Vec<Exclusion>,
}

/// One execution: the joined trajectory, its check, and how each segment went.
#[derive(Debug, Clone, Serialize)]
pub struct Execution {
    /// True only when every segment was accepted and the joined trajectory passed the dense
    /// ground-truth check.
    pub success: bool,
    /// Why not, when not.
    pub reason: Option<String>,
    /// Per segment.
    pub segments: Vec<ExecutionSegment>,
    /// The joined joint trajectory (present when every segment was accepted).
    #[serde(skip)]
    pub trajectory: Option<JointTrajectory>,
    /// The ground-truth check of the joined trajectory.
    pub check: Option<CheckReport>,
    /// Smallest obstacle clearance of the joined trajectory on the dense check (m).
    pub min_clearance_m: Option<f64>,
    /// Online time without the ground-truth checks (s).
    pub online_s: f64,
    /// Time of the ground-truth checks (s): per accepted attempt and the final one.
    pub check_s: f64,
    /// Time of the final dense check of the joined trajectory alone (s; 0 when no trajectory
    /// was joined).
    pub final_check_s: f64,
    /// Attempts that reached the threshold (all segments).
    pub threshold_accepts: usize,
    /// Of those, the ones the ground-truth check rejected.
    pub threshold_false_accepts: usize,
}
