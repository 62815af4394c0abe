//! Algorithm 2: movement adaptation with task-constrained ProMPs — modes, via-point grids,
//! fine-tuning, thresholds, segments (paper §3, Algorithm 2, method.md §7).
//!
//! Two stages with a seam between them:
//! - **offline** ([`plan()`]): per segment and per mode (above / left / right), N safe tool
//!   trajectories from the via-point grid → IK → a joint ProMP → feature steps → Algorithm 1 and
//!   the refit → the bounds μ*_t ± 2σ*_t and initial values Ψ_tᵀ μ*_w → the threshold from a
//!   sweep of the grid (success number against the ground-truth check, Figure 4c) → excluded
//!   modes with their reasons. The result is a versioned, serialisable [`Plan`].
//! - **online** ([`Executor::execute`]): per segment, sample a mode and a via-point from
//!   N(μ_xyz, σ_xyz) of its grid, generalise, fine-tune, bounded IK with the plan's bounds and
//!   initial values; accept when the success number reaches the threshold *and* the
//!   ground-truth check passes, else resample (bounded). Segments share their boundary
//!   configurations, so the joined trajectory has no jump; it is checked densely end to end.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | k | [`crate::demo::Mode`] | mode: above, left (+y), right (−y) |
//! | t_via, p_via | [`ModePlan::via_step`], [`ModePlan::grid`] | feature via-point step and grid |
//! | (μ_xyz, σ_xyz) | [`ModePlan::via_mean`], [`ModePlan::via_std`] | sampling Gaussian of the via-point |
//! | q_t^safe ∈ (μ*_t − 2σ*_t, μ*_t + 2σ*_t) | [`ModePlan::bounds`] | per-step IK band (∩ hardware limits) |
//! | q_t⁰ = Ψ_tᵀ μ_w* | [`ModePlan::initial_q`] | per-step IK initial value |
//! | t_feature | [`ModePlan::feature_steps`] | steps where a constraint had P < α |
//! | success number | [`SweepPoint::success_number`] | feature steps whose bounded IK converged |
//! | threshold | [`ModePlan::threshold`] | accept when success number ≥ threshold |
//!
//! | module | what |
//! |---|---|
//! | `grid` | templates, t_via, via-point grids, the sampling Gaussian |
//! | `fine_tune` | obstacle footprints, the tool-sphere test, fine-tuning |
//! | `ik` | two-sided trajectory IK and the training joint sets |
//! | `segments` | segment boundaries for several obstacles |
//! | `plan` | the offline stage and the plan file |
//! | `execute` | the online stage |
//! | `result` | the result record of a run (`result.json`, the Python result dict) |

pub mod execute;
pub mod fine_tune;
pub mod grid;
pub mod ik;
pub mod plan;
pub mod result;
pub mod segments;

pub use execute::{Execution, ExecutionSegment, Executor, MODE_BLOCK_ATTEMPTS, ModeChoice};
pub use plan::{
    AdaptEvent, AdaptObserver, AdaptOptions, AdaptScene, Demonstrations, ModePlan, NoObserver,
    PLAN_VERSION, Plan, SegmentPlan, SweepPoint, plan,
};

/// Radius of the sphere that models the tool (gripper and link 7) in the quick safety test of
/// the fine-tuning (method.md §7), m: the xArm gripper body capsule (radius 0.074 m, half length
/// 0.016 m) plus 1 cm.
pub const TOOL_SPHERE_RADIUS_M: f64 = 0.10;
/// Height the tool point keeps above an obstacle's top in mode `above`, m.
pub const ABOVE_MARGIN_M: f64 = 0.02;
/// Extra distance a fine-tuned point is moved beyond the safety boundary, m.
pub const FINE_TUNE_EXTRA_M: f64 = 0.005;
/// Bounded number of fine-tuning rounds per trajectory.
pub const FINE_TUNE_ROUNDS: usize = 8;
/// Half range of the via-point grids in y and z (and z for `above`), m (method.md units).
pub const VIA_HALF_RANGE_M: f64 = 0.1;
/// Links of the xArm7 that make up the tool for the "tool-safe" filter of the training sets.
pub const XARM7_TOOL_LINKS: [&str; 2] = ["link7", "xarm_gripper_base_link"];
/// Links of the xArm7 whose collisions the dangerous scene provokes (paper §4.2).
pub const XARM7_DANGER_LINKS: [&str; 3] = ["link4", "link5", "link6"];
