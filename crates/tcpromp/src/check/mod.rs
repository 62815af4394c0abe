//! The ground-truth trajectory check of method.md §7: dense interpolation, clearances, limits,
//! walls, self-collision. Everything that reports "success" goes through [`check_trajectory`].
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_i | `trajectory.q.row(i)` | joint positions of step i (rad) |
//! | q_i,j | | q_i + (j / n_sub)(q_{i+1} − q_i), sub-step j ∈ [0, n_sub) (linear in joint space) |
//! | n_sub | `CheckSettings::sub_steps` | interpolation sub-steps per step (≥ 10) |
//! | d_lm | `PairMinimum::min_clearance_m` | min over samples of link l's clearance to obstacle m |
//! | margin | `CheckSettings::clearance_margin_m` | required obstacle clearance (m) |
//!
//! A trajectory is clear only when, at every sample, every link capsule (the base included) keeps
//! at least the margin from every obstacle, every joint is within its hardware limits, the wall
//! points are on the allowed side of every wall, every self-collision pair is apart (distance
//! ≥ 0), and the first and last tool positions are within the tolerance of the start and end.
//! `clear` is computed from the violation list in one place; NaN in any measure counts as a
//! violation.

mod dense;
pub mod validity;

pub use dense::SKIP_MARGIN_M;

use crate::geometry::{ArmClearance, ClearanceModel, Obstacle, RobotGeometry, SelfClearance, Wall};
use crate::robot::Chain;
use crate::trajectory::JointTrajectory;
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::Serialize;

/// Which points must stay on the allowed side of the walls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WallPoints {
    /// The tool point only (the paper's virtual walls bound the tool position).
    #[default]
    ToolPoint,
    /// Every capsule of every moving link.
    AllCapsules,
}

/// Settings of the check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CheckSettings {
    /// Interpolation sub-steps per step, linear in joint space (≥ 10).
    pub sub_steps: usize,
    /// Required clearance between every link capsule and every obstacle (m).
    pub clearance_margin_m: f64,
    /// Allowed distance of the first/last tool position from the start/end (m).
    pub endpoint_tolerance_m: f64,
    /// Which points the walls apply to.
    pub wall_points: WallPoints,
}

impl Default for CheckSettings {
    fn default() -> Self {
        CheckSettings {
            sub_steps: 10,
            clearance_margin_m: 0.0,
            endpoint_tolerance_m: 1e-3,
            wall_points: WallPoints::ToolPoint,
        }
    }
}

/// What a trajectory must stay clear of, and where it must start and end.
#[derive(Debug, Clone, Copy)]
pub struct CheckScene<'a> {
    /// The robot chain.
    pub chain: &'a Chain,
    /// Its capsules and self-collision pairs.
    pub geometry: &'a RobotGeometry,
    /// Obstacles (world frame).
    pub obstacles: &'a [Obstacle],
    /// Walls (world frame).
    pub walls: &'a [Wall],
    /// Required first tool position (world, m).
    pub start: Vector3<f64>,
    /// Required last tool position (world, m).
    pub end: Vector3<f64>,
}

#[cfg(test)]
impl<'a> CheckScene<'a> {
    /// A check scene whose start and end are the origin, for the tests that judge clearances,
    /// limits and walls only.
    pub(crate) fn without_ends(
        chain: &'a Chain,
        geometry: &'a RobotGeometry,
        obstacles: &'a [Obstacle],
        walls: &'a [Wall],
    ) -> Self {
        CheckScene {
            chain,
            geometry,
            obstacles,
            walls,
            start: Vector3::zeros(),
            end: Vector3::zeros(),
        }
    }
}

impl<'a> CheckScene<'a> {
    /// The check scene of a resolved [`Scene`](crate::scene::Scene): its obstacles, walls, and
    /// start and end tool positions, with the given chain and geometry.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the scene has no start or no end pose (the check needs both).
    pub fn from_scene(
        scene: &'a crate::scene::Scene,
        chain: &'a Chain,
        geometry: &'a RobotGeometry,
    ) -> Result<Self> {
        let pose = |p: &Option<crate::scene::TaskPose>, what: &str| {
            p.map(|p| p.position).ok_or_else(|| {
                Error::invalid(
                    format!("scene {}", scene.name),
                    format!("has no {what} pose; the trajectory check needs [start] and [end]"),
                )
            })
        };
        Ok(CheckScene {
            chain,
            geometry,
            obstacles: &scene.obstacles,
            walls: &scene.walls,
            start: pose(&scene.start, "start")?,
            end: pose(&scene.end, "end")?,
        })
    }
}

/// Where along the trajectory a value was found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Where {
    /// Step index.
    pub step: usize,
    /// Sub-step index within the step (0 = the step itself).
    pub sub_step: usize,
    /// Interpolated time (s).
    pub t: f64,
}

/// The minimum of one pair's distance over the trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairMinimum {
    /// "link/obstacleM" or "linkA/linkB".
    pub label: String,
    /// Minimum signed distance (m).
    pub min_clearance_m: f64,
    /// Where it occurs.
    pub at: Where,
}

/// The worst excursion of one joint beyond its limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointLimitViolation {
    /// Joint name.
    pub joint: String,
    /// Position at the worst sample (rad or m).
    pub position: f64,
    /// Lower limit.
    pub min: f64,
    /// Upper limit.
    pub max: f64,
    /// Where.
    pub at: Where,
}

/// The worst crossing of one wall.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WallViolation {
    /// Wall index.
    pub wall: usize,
    /// What crossed: "tool" or a link name.
    pub part: String,
    /// How far beyond the wall (m, > 0).
    pub depth_m: f64,
    /// Where.
    pub at: Where,
}

/// The outcome of [`check_trajectory`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    /// True only when `violations` is empty.
    pub clear: bool,
    /// Number of configurations checked.
    pub n_samples: usize,
    /// Settings used.
    pub settings: CheckSettings,
    /// Per (link, obstacle): minimum clearance and where (every link with geometry).
    pub obstacle_clearances: Vec<PairMinimum>,
    /// Per self-collision pair: minimum distance and where.
    pub self_collision: Vec<PairMinimum>,
    /// Joints beyond their limits (worst sample per joint).
    pub joint_limit_violations: Vec<JointLimitViolation>,
    /// Walls crossed (worst sample per wall and part).
    pub wall_violations: Vec<WallViolation>,
    /// Distance of the first tool position from the start (m).
    pub start_error_m: f64,
    /// Distance of the last tool position from the end (m).
    pub end_error_m: f64,
    /// Every violation, human-readable.
    pub violations: Vec<String>,
}

fn validate(
    scene: &CheckScene,
    trajectory: &JointTrajectory,
    settings: &CheckSettings,
) -> Result<()> {
    let n_dofs = scene.chain.n_dofs();
    if trajectory.n_dofs() != n_dofs {
        return Err(Error::DimensionMismatch {
            what: format!("joint trajectory for {}", scene.chain.name()),
            expected: n_dofs,
            found: trajectory.n_dofs(),
        });
    }
    if scene.geometry.n_dofs != n_dofs {
        return Err(Error::invalid(
            "robot geometry",
            format!(
                "made for a chain with {} dofs, the chain has {n_dofs}",
                scene.geometry.n_dofs
            ),
        ));
    }
    if let Some(l) = scene
        .geometry
        .links
        .iter()
        .find(|l| l.frame >= scene.chain.n_frames())
    {
        return Err(Error::invalid(
            "robot geometry",
            format!(
                "link {} refers to frame {} not in the chain",
                l.name, l.frame
            ),
        ));
    }
    // Re-validate: the fields are public, so a trajectory may not have come through `new`.
    JointTrajectory::new(trajectory.times.clone(), trajectory.q.clone())?;
    if settings.sub_steps < 10 {
        return Err(Error::invalid(
            "check sub-steps",
            format!(
                "{} given; the ground-truth check needs at least 10 per step",
                settings.sub_steps
            ),
        ));
    }
    let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
    if !finite_nonneg(settings.clearance_margin_m) || !finite_nonneg(settings.endpoint_tolerance_m)
    {
        return Err(Error::invalid(
            "check settings",
            "clearance margin and endpoint tolerance must be finite and ≥ 0 (m)",
        ));
    }
    crate::error::ensure_finite("start position", scene.start.as_slice())?;
    crate::error::ensure_finite("end position", scene.end.as_slice())?;
    validate_obstacles_and_walls(scene.obstacles, scene.walls)
}

/// Every obstacle valid and every wall a finite unit normal with a finite offset; the check and
/// the planners' validity test share it.
pub(crate) fn validate_obstacles_and_walls(obstacles: &[Obstacle], walls: &[Wall]) -> Result<()> {
    for (i, o) in obstacles.iter().enumerate() {
        o.validate()
            .map_err(|e| Error::invalid(format!("obstacle {i}"), e.to_string()))?;
    }
    for (i, w) in walls.iter().enumerate() {
        let ok = w.offset.is_finite()
            && w.normal.iter().all(|v| v.is_finite())
            && (w.normal.norm() - 1.0).abs() < 1e-9;
        if !ok {
            return Err(Error::invalid(
                format!("wall {i}"),
                "needs a finite unit normal and a finite offset (build it with Wall::new)",
            ));
        }
    }
    Ok(())
}

/// `value < bound`, or NaN (a NaN measure is a violation).
fn below(value: f64, bound: f64) -> bool {
    value.is_nan() || value < bound
}

/// `value > bound`, or NaN (a NaN measure is a violation).
fn exceeds(value: f64, bound: f64) -> bool {
    value.is_nan() || value > bound
}

/// Keeps the smaller value and its place; NaN always replaces (so it is reported).
fn keep_min(slot: &mut (f64, Where), value: f64, at: Where) {
    if !slot.0.is_nan() && (value.is_nan() || value < slot.0) {
        *slot = (value, at);
    }
}

/// Checks a joint trajectory against a scene (method.md §7).
///
/// # Errors
/// [`Error::DimensionMismatch`] for a wrong joint count, [`Error::NotFinite`] for NaN,
/// [`Error::InvalidInput`] for fewer than 2 steps, times that do not strictly increase, fewer than
/// 10 sub-steps, a negative margin or tolerance, or an invalid obstacle or wall. A trajectory that
/// is not clear is *not* an error: it is a report with `clear == false`.
pub fn check_trajectory(
    scene: &CheckScene,
    trajectory: &JointTrajectory,
    settings: &CheckSettings,
) -> Result<CheckReport> {
    validate(scene, trajectory, settings)?;
    let chain = scene.chain;
    let all_links: Vec<usize> = (0..scene.geometry.links.len()).collect();
    let arm =
        ArmClearance::with_links(scene.geometry.clone(), scene.obstacles.to_vec(), all_links)?;
    let selfc = SelfClearance::new(scene.geometry.clone());
    let dense::Sampled {
        obstacle_min,
        self_min,
        limit_worst,
        wall_worst,
        first_tool,
        last_tool,
        n_samples,
        n_kinematics: _,
    } = dense::Job {
        scene,
        trajectory,
        settings,
        arm: &arm,
        selfc: &selfc,
    }
    .sample();
    let n_parts = 1 + scene.geometry.links.len();
    let limits = chain.limits();
    let mut violations = Vec::new();
    let obstacle_clearances: Vec<PairMinimum> = obstacle_min
        .iter()
        .enumerate()
        .map(|(i, &(v, at))| PairMinimum {
            label: arm.pair_label(i),
            min_clearance_m: v,
            at,
        })
        .collect();
    for p in &obstacle_clearances {
        if below(p.min_clearance_m, settings.clearance_margin_m) {
            violations.push(format!(
                "{}: clearance {:.4} m below the margin {:.4} m at step {} sub-step {} (t = {:.3} s)",
                p.label, p.min_clearance_m, settings.clearance_margin_m, p.at.step, p.at.sub_step, p.at.t
            ));
        }
    }
    let self_collision: Vec<PairMinimum> = self_min
        .iter()
        .enumerate()
        .map(|(i, &(v, at))| PairMinimum {
            label: selfc.pair_label(i),
            min_clearance_m: v,
            at,
        })
        .collect();
    for p in &self_collision {
        if below(p.min_clearance_m, 0.0) {
            violations.push(format!(
                "self-collision {}: distance {:.4} m at step {} sub-step {} (t = {:.3} s)",
                p.label, p.min_clearance_m, p.at.step, p.at.sub_step, p.at.t
            ));
        }
    }
    let names = chain.dof_names();
    let joint_limit_violations: Vec<JointLimitViolation> = limit_worst
        .iter()
        .enumerate()
        .filter_map(|(k, w)| {
            w.map(|(_, position, at)| JointLimitViolation {
                joint: names[k].to_string(),
                position,
                min: limits[k].0,
                max: limits[k].1,
                at,
            })
        })
        .collect();
    for v in &joint_limit_violations {
        violations.push(format!(
            "joint {} at {:.4} outside [{:.4}, {:.4}] at step {} sub-step {}",
            v.joint, v.position, v.min, v.max, v.at.step, v.at.sub_step
        ));
    }
    let wall_violations: Vec<WallViolation> = wall_worst
        .iter()
        .enumerate()
        .filter_map(|(i, w)| {
            w.map(|(depth_m, at)| WallViolation {
                wall: i / n_parts,
                part: match i % n_parts {
                    0 => "tool".to_string(),
                    p => scene.geometry.links[p - 1].name.clone(),
                },
                depth_m,
                at,
            })
        })
        .collect();
    for v in &wall_violations {
        violations.push(format!(
            "wall {}: {} {:.4} m beyond it at step {} sub-step {}",
            v.wall, v.part, v.depth_m, v.at.step, v.at.sub_step
        ));
    }
    let start_error_m = (first_tool - scene.start).norm();
    let end_error_m = (last_tool - scene.end).norm();
    for (what, e) in [("start", start_error_m), ("end", end_error_m)] {
        if exceeds(e, settings.endpoint_tolerance_m) {
            violations.push(format!(
                "{what}: tool {:.4} m from the required position (tolerance {:.4} m)",
                e, settings.endpoint_tolerance_m
            ));
        }
    }
    Ok(CheckReport {
        clear: violations.is_empty(),
        n_samples,
        settings: *settings,
        obstacle_clearances,
        self_collision,
        joint_limit_violations,
        wall_violations,
        start_error_m,
        end_error_m,
        violations,
    })
}
