//! The offline stage of Algorithm 2 and its plan file (paper §3.1–3.2, method.md §7).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | N | [`ModePlan::training`] | safe tool trajectories that survive IK and the tool filter |
//! | (μ_w⁰, Σ_w⁰) → (μ_w*, Σ_w*) | `optimize_promp` | Algorithm 1 and the refit |
//! | (μ*_t ± 2σ*_t) ∩ limits | [`ModePlan::bounds`] | IK band per step, T × n_dofs × [lo, hi] |
//! | q_t⁰ | [`ModePlan::initial_q`] | Ψ_tᵀ μ_w*, T × n_dofs |
//! | threshold | [`ModePlan::threshold`] | from the sweep of the grid ([`ModePlan::sweep`]) |
//!
//! The threshold: every grid via-point is executed as online (generalise, fine-tune, bounded IK)
//! and checked by the ground-truth check. The threshold is the smallest success number above
//! which no swept trajectory failed ([`ModePlan::separable`]); when no threshold separates them,
//! the one that accepts the most successes minus failures (the online ground-truth check then
//! rejects the rest, and the result counts them). A mode is excluded, with its reason, when it
//! cannot pass the obstacle (above an obstacle too high for the walls), when fewer than two
//! training trajectories survive, or when no swept via-point passes the check — the last two
//! after one retry with the grid's ranges ×[`WIDER_GRID_SCALE`] (the remedy the paper's discussion suggests).

use super::execute::{ModeRuntime, bounded_ik};
use super::fine_tune::{footprint, tool_trajectory};
use super::grid::{feature_step, grid_gaussian, template_from, via_grid_scaled};
use super::ik::{SegmentScene, ik_targets, joint_set, min_clearance_of};
use super::segments::{BoundaryKind, segments, wall_z_limit};
use super::{ABOVE_MARGIN_M, XARM7_DANGER_LINKS, XARM7_TOOL_LINKS};
use crate::check::{CheckScene, CheckSettings, check_trajectory};
use crate::constraints::ConstraintSet;
use crate::constraints::{Repellers, TaskConstraints, VirtualWall};
use crate::demo::{Mode, SyntheticDemonstrator, Trajectory};
use crate::generalize::Template;
use crate::geometry::{
    ArmClearance, Capsule, Cylinder, Obstacle, RobotGeometry, Wall, distance_capsule_obstacle,
};
use crate::optimize::promp::initial_marginals;
use crate::optimize::refit::RefitOptions;
use crate::optimize::robot::{optimize_promp, range_kept};
use crate::optimize::{Algorithm1Options, StepConstraints, optimize_marginals};
use crate::promp::{Basis, FitOptions, ProMp};
use crate::robot::{Chain, IkOptions, IkSolver, IkTarget};
use crate::scene::{RobotSpec, Scene, TaskPose};
use crate::trajectory::JointTrajectory;
use crate::{Error, Result};
use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;

/// Version of the plan file format; a plan with another version is rejected on load.
pub const PLAN_VERSION: u32 = 2;
/// The `format` tag of a plan file.
pub const PLAN_FORMAT: &str = "tcpromp-adapt-plan";

/// Settings of the offline stage.
#[derive(Debug, Clone)]
pub struct AdaptOptions {
    /// Grid values per varied axis (above: n³ via-points, left / right: n²).
    pub grid_per_axis: usize,
    /// Basis functions per joint of the ProMPs.
    pub n_basis: usize,
    /// ε on the diagonal of Σ_w (rad²); 1e-9 keeps the ±2σ corners within the 1 mm waypoints.
    pub cov_regularization: f64,
    /// Floor of Σ_n (rad²).
    pub noise_floor: f64,
    /// Resamples per segment online before the execution gives up.
    pub max_resamples: usize,
    /// Links that make up the tool (training trajectories where they touch an obstacle are
    /// dropped).
    pub tool_links: Vec<String>,
    /// Links counted separately when they hit an obstacle on a training trajectory.
    pub danger_links: Vec<String>,
    /// Algorithm 1 settings.
    pub algorithm1: Algorithm1Options,
    /// Refit settings.
    pub refit: RefitOptions,
}

impl Default for AdaptOptions {
    fn default() -> Self {
        AdaptOptions {
            grid_per_axis: 4,
            n_basis: 35,
            cov_regularization: 1e-9,
            noise_floor: 1e-9,
            max_resamples: 100,
            tool_links: XARM7_TOOL_LINKS.iter().map(|s| s.to_string()).collect(),
            danger_links: XARM7_DANGER_LINKS.iter().map(|s| s.to_string()).collect(),
            algorithm1: Algorithm1Options::default(),
            refit: RefitOptions::default(),
        }
    }
}

/// One prepared (T-step) demonstration per mode.
#[derive(Debug, Clone)]
pub struct Demonstrations {
    /// Over the obstacle.
    pub above: Trajectory,
    /// Around its +y side.
    pub left: Trajectory,
    /// Around its −y side.
    pub right: Trajectory,
}

impl Demonstrations {
    /// The synthetic demonstrations of `seed` (the shipped `data/demos/<mode>.csv` are seed 7),
    /// prepared to `n_steps` steps.
    ///
    /// # Errors
    /// Those of the demonstrator and of [`crate::demo::prepare`].
    pub fn synthetic(seed: u64, n_steps: usize) -> Result<Self> {
        let one =
            |m: Mode| crate::demo::prepare(&SyntheticDemonstrator::new(m).generate(seed)?, n_steps);
        Ok(Demonstrations {
            above: one(Mode::Above)?,
            left: one(Mode::Left)?,
            right: one(Mode::Right)?,
        })
    }

    /// The demonstration of `mode`.
    pub fn get(&self, mode: Mode) -> &Trajectory {
        match mode {
            Mode::Above => &self.above,
            Mode::Left => &self.left,
            Mode::Right => &self.right,
        }
    }
}

/// A scene ready for Algorithm 2: the robot with its capsules, obstacles, walls, start and end.
#[derive(Debug, Clone)]
pub struct AdaptScene {
    /// Scene name.
    pub name: String,
    /// The robot.
    pub chain: Arc<Chain>,
    /// Its capsules.
    pub geometry: RobotGeometry,
    /// Obstacles (world frame).
    pub obstacles: Vec<Obstacle>,
    /// Walls (world frame).
    pub walls: Vec<Wall>,
    /// Task start tool pose.
    pub start: TaskPose,
    /// Task end tool pose.
    pub end: TaskPose,
    /// The scene resolved into the world frame ([`Scene::to_json`]): a plan is only used with the
    /// scene it was made for.
    pub fingerprint: serde_json::Value,
}

impl AdaptScene {
    /// The adaptation scene of a loaded scene file.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the scene has no start or end pose, no obstacle, or a robot
    /// other than the built-in `xarm7` (the only one with link capsules).
    pub fn from_scene(scene: &Scene) -> Result<Self> {
        if !matches!(&scene.robot, RobotSpec::Builtin(n) if n == "xarm7") {
            return Err(Error::invalid(
                format!("scene {} robot", scene.name),
                "Algorithm 2 needs the robot's link capsules; only the built-in xarm7 has them",
            ));
        }
        let pose = |p: &Option<TaskPose>, what: &str| {
            p.ok_or_else(|| {
                Error::invalid(
                    format!("scene {}", scene.name),
                    format!("has no [{what}] pose; adaptation needs [start] and [end]"),
                )
            })
        };
        if scene.obstacles.is_empty() {
            return Err(Error::invalid(
                format!("scene {} obstacles", scene.name),
                "none given; Algorithm 2 moves around at least one obstacle",
            ));
        }
        let chain = scene.chain()?;
        let geometry = RobotGeometry::xarm7(&chain)?;
        Ok(AdaptScene {
            name: scene.name.clone(),
            chain: Arc::new(chain),
            geometry,
            obstacles: scene.obstacles.clone(),
            walls: scene.walls.clone(),
            start: pose(&scene.start, "start")?,
            end: pose(&scene.end, "end")?,
            fingerprint: scene.to_json(),
        })
    }

    /// The obstacles' enclosing vertical cylinders.
    pub fn footprints(&self) -> Vec<Cylinder> {
        self.obstacles.iter().map(footprint).collect()
    }
}

/// Progress of the offline stage, for an observer (the library never prints).
#[derive(Debug, Clone)]
pub enum AdaptEvent<'a> {
    /// The segments and their boundary configurations are known.
    Segments {
        /// Number of segments.
        n_segments: usize,
    },
    /// One mode of one segment is prepared (or excluded).
    ModeDone {
        /// Segment index.
        segment: usize,
        /// The mode's plan.
        mode: &'a ModePlan,
    },
}

/// Receives [`AdaptEvent`]s; called from worker threads.
pub trait AdaptObserver: Sync {
    /// One event.
    fn event(&self, event: &AdaptEvent<'_>);
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl AdaptObserver for NoObserver {
    fn event(&self, _: &AdaptEvent<'_>) {}
}

/// Training-set counts of a mode.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingCounts {
    /// Grid via-points (= generalised tool trajectories).
    pub grid: usize,
    /// Trajectories kept for the ProMP.
    pub kept: usize,
    /// Dropped: IK failed at some step.
    pub ik_failures: usize,
    /// Dropped: a tool link touches an obstacle.
    pub tool_unsafe: usize,
    /// Kept, but a danger link hits an obstacle (what Algorithm 1 must repair).
    pub danger_link_hits: usize,
}

/// What Algorithm 1 did for a mode.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OptimizationSummary {
    /// An estimate: no feature step ended infeasible or in a numerical failure under the
    /// moment-matched probabilities of Algorithm 1.
    pub estimated_all_feasible: bool,
    /// The sampling verdict on the refitted ProMP (`optimize::verify`): every chance constraint
    /// at every step holds within 3 standard errors. Algorithm 2 does not need it (every
    /// executed trajectory goes through the ground-truth check); it is recorded so that a plan
    /// says what its ProMP is.
    pub sampling_verified: bool,
    /// Share of sampled trajectories of the refitted ProMP that enter some obstacle (`None`
    /// when the refit failed and there is no ProMP to sample).
    pub sampled_obstacle_violation_rate: Option<f64>,
    /// Feature steps that ended infeasible or failed.
    pub infeasible_steps: Vec<usize>,
    /// Share of the initial 2σ ranges kept.
    pub range_kept: f64,
    /// Optimisations 1 and 2 (s).
    pub time_s: f64,
    /// The refit's error when it failed (the bands then come from Optimisation 1's marginals).
    pub refit_error: Option<String>,
}

fn summarize(
    r: &crate::optimize::MarginalsResult,
    range_kept: f64,
    time_s: f64,
    refit_error: Option<String>,
    verification: Option<&crate::optimize::verify::Verification>,
) -> OptimizationSummary {
    let infeasible_steps = r
        .feature_steps
        .iter()
        .zip(&r.reports)
        .filter(|(_, s)| {
            !matches!(
                s.status,
                crate::optimize::StepStatus::Converged | crate::optimize::StepStatus::MaxIters
            )
        })
        .map(|(t, _)| *t)
        .collect();
    OptimizationSummary {
        estimated_all_feasible: r.estimated_all_feasible(),
        sampling_verified: verification.is_some_and(|v| v.passed),
        sampled_obstacle_violation_rate: verification.map(|v| v.obstacle_union_violation_rate),
        infeasible_steps,
        range_kept,
        time_s,
        refit_error,
    }
}

/// One swept grid via-point: its success number and the ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// The via-point (m).
    pub via: [f64; 3],
    /// Feature steps whose bounded IK converged.
    pub success_number: usize,
    /// Every step has a joint solution (bounded, or in the hardware limits as a fallback).
    pub executable: bool,
    /// The ground-truth check passed (false when not executable).
    pub clear: bool,
    /// Smallest obstacle clearance on the dense check (m; null when not executable).
    pub min_clearance_m: Option<f64>,
    /// The check's first violation (or why there is no joint solution), when not clear.
    pub violation: Option<String>,
    /// 1/η (method.md §8: (L/L_min)(ΔP/ΔP_min)) of the swept trajectory, when it is clear.
    pub cost: Option<f64>,
}

/// The offline result of one mode of one segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModePlan {
    /// The mode.
    pub mode: Mode,
    /// Why the mode cannot be used (`None`: usable).
    pub excluded: Option<String>,
    /// Step times of the template (s).
    pub times_s: Vec<f64>,
    /// Template positions (m), T.
    pub template_positions: Vec<[f64; 3]>,
    /// Template orientations (w, x, y, z), T.
    pub template_orientations_wxyz: Vec<[f64; 4]>,
    /// t_via.
    pub via_step: usize,
    /// The feature via-point grid (m).
    pub grid: Vec<[f64; 3]>,
    /// μ_xyz of the sampling Gaussian (m): the mean of the sampling set — the better half, by
    /// cost, of the grid via-points whose swept trajectory reached the threshold and passed the
    /// ground-truth check (see [`sampling_gaussian`]).
    pub via_mean: [f64; 3],
    /// σ_xyz of the sampling Gaussian (m): the sampling set's spread, at least
    /// [`SAMPLING_STD_FLOOR`] × the grid's σ on every axis the grid varies.
    pub via_std: [f64; 3],
    /// Mean 1/η of the sampling set's swept trajectories: what an execution of this mode is
    /// expected to cost; the online mode order uses it.
    pub expected_cost: Option<f64>,
    /// Training-set counts.
    pub training: TrainingCounts,
    /// Feature steps found by Algorithm 1.
    pub feature_steps: Vec<usize>,
    /// Algorithm 1 summary.
    pub optimization: OptimizationSummary,
    /// IK band per step and dof: (μ*_t − 2σ*_t, μ*_t + 2σ*_t) ∩ hardware limits, T × n_dofs.
    pub bounds: Vec<Vec<[f64; 2]>>,
    /// IK initial value per step: Ψ_tᵀ μ_w*, T × n_dofs.
    pub initial_q: Vec<Vec<f64>>,
    /// The grid sweep.
    pub sweep: Vec<SweepPoint>,
    /// Accept when the success number is ≥ this.
    pub threshold: usize,
    /// The threshold separates every swept success from every swept failure.
    pub separable: bool,
    /// Swept failures the threshold accepts (0 when separable).
    pub grid_false_accepts: usize,
    /// Offline time of this mode (s).
    pub offline_s: f64,
    /// Scale of the grid's ranges (1: the paper's grid; [`WIDER_GRID_SCALE`] after a retry).
    #[serde(default = "one")]
    pub grid_scale: f64,
}

fn one() -> f64 {
    1.0
}

impl ModePlan {
    fn excluded(mode: Mode, reason: String) -> ModePlan {
        ModePlan {
            mode,
            excluded: Some(reason),
            times_s: Vec::new(),
            template_positions: Vec::new(),
            template_orientations_wxyz: Vec::new(),
            via_step: 0,
            grid: Vec::new(),
            via_mean: [0.0; 3],
            via_std: [0.0; 3],
            expected_cost: None,
            training: TrainingCounts::default(),
            feature_steps: Vec::new(),
            optimization: OptimizationSummary::default(),
            bounds: Vec::new(),
            initial_q: Vec::new(),
            sweep: Vec::new(),
            threshold: 0,
            separable: false,
            grid_false_accepts: 0,
            offline_s: 0.0,
            grid_scale: 1.0,
        }
    }

    /// The template trajectory stored in the plan.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a non-unit orientation or mismatched lengths.
    pub fn template(&self) -> Result<Trajectory> {
        let orientations = self
            .template_orientations_wxyz
            .iter()
            .enumerate()
            .map(|(t, q)| {
                crate::io::unit_quaternion_wxyz(*q, 1e-6).map_err(|norm| {
                    Error::invalid(
                        format!("template orientation of step {t}"),
                        format!("quaternion norm {norm}, not 1"),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Trajectory::new(
            self.times_s.clone(),
            self.template_positions
                .iter()
                .map(|p| Vector3::new(p[0], p[1], p[2]))
                .collect(),
            Some(orientations),
        )
    }
}

/// The offline result of one segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentPlan {
    /// Segment index.
    pub index: usize,
    /// Index of the obstacle the segment passes.
    pub obstacle: usize,
    /// Local start (m).
    pub start: [f64; 3],
    /// Local end (m).
    pub end: [f64; 3],
    /// Tool orientation at the start (w, x, y, z).
    pub start_orientation_wxyz: [f64; 4],
    /// Tool orientation at the end (w, x, y, z).
    pub end_orientation_wxyz: [f64; 4],
    /// How the end was chosen.
    pub end_kind: BoundaryKind,
    /// Joint configuration at the start, shared with the previous segment (rad).
    pub start_q: Vec<f64>,
    /// Joint configuration at the end, shared with the next segment (rad).
    pub end_q: Vec<f64>,
    /// One plan per mode (above, left, right).
    pub modes: Vec<ModePlan>,
    /// Offline time of the segment (s).
    pub offline_s: f64,
}

/// The offline result: everything online execution needs. Versioned JSON ([`Plan::to_json`],
/// [`Plan::from_json_str`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Always [`PLAN_FORMAT`].
    pub format: String,
    /// [`PLAN_VERSION`].
    pub version: u32,
    /// The scene the plan was made for (resolved, [`Scene::to_json`]).
    pub scene: serde_json::Value,
    /// Robot name.
    pub robot: String,
    /// Dofs of the robot.
    pub n_dofs: usize,
    /// Resamples per segment online.
    pub max_resamples: usize,
    /// The segments, in order.
    pub segments: Vec<SegmentPlan>,
    /// Offline wall-clock time (s; segments run in parallel).
    pub offline_s: f64,
}

fn invalid_plan(source: &str, what: impl std::fmt::Display) -> Error {
    Error::invalid(format!("plan {source}"), what.to_string())
}

impl Plan {
    /// The plan as pretty JSON.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when serialisation fails (non-finite numbers cannot occur: the
    /// plan is validated when made).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self)
            .map_err(|e| Error::invalid("plan", format!("cannot be written as JSON: {e}")))
    }

    /// Reads and validates a plan (`source` names it in errors).
    ///
    /// # Errors
    /// [`Error::Parse`] for malformed JSON or missing fields; [`Error::InvalidInput`] for another
    /// format or version, or values that are out of range or inconsistent.
    pub fn from_json_str(text: &str, source: &str) -> Result<Plan> {
        let plan: Plan = serde_json::from_str(text)
            .map_err(|e| Error::parse(source, e.line(), format!("not a plan file: {e}")))?;
        plan.validate(source)?;
        Ok(plan)
    }

    /// Checks the plan's values: format and version, shapes, finite numbers, bands lo ≤ hi.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming the first bad field.
    pub fn validate(&self, source: &str) -> Result<()> {
        if self.format != PLAN_FORMAT {
            return Err(invalid_plan(
                source,
                format!("format {:?}, expected {PLAN_FORMAT:?}", self.format),
            ));
        }
        if self.version != PLAN_VERSION {
            return Err(invalid_plan(
                source,
                format!(
                    "version {} but this program reads version {PLAN_VERSION}; make a new plan",
                    self.version
                ),
            ));
        }
        if self.segments.is_empty() {
            return Err(invalid_plan(source, "has no segments"));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (i, s) in self.segments.iter().enumerate() {
            let at = |f: &str| format!("segment {i}: {f}");
            if s.index != i {
                return Err(invalid_plan(source, at("index out of order")));
            }
            if !finite(&s.start) || !finite(&s.end) {
                return Err(invalid_plan(source, at("start or end not finite")));
            }
            if s.start_q.len() != self.n_dofs || s.end_q.len() != self.n_dofs {
                return Err(invalid_plan(source, at("start_q / end_q length != n_dofs")));
            }
            if !finite(&s.start_q) || !finite(&s.end_q) {
                return Err(invalid_plan(source, at("start_q / end_q not finite")));
            }
            if i > 0 && self.segments[i - 1].end_q != s.start_q {
                return Err(invalid_plan(
                    source,
                    at("start_q differs from the previous segment's end_q"),
                ));
            }
            for m in &s.modes {
                if m.excluded.is_some() {
                    continue;
                }
                let at = |f: &str| format!("segment {i} mode {}: {f}", m.mode.name());
                let n = m.times_s.len();
                if n < 3
                    || m.template_positions.len() != n
                    || m.template_orientations_wxyz.len() != n
                {
                    return Err(invalid_plan(
                        source,
                        at("template lengths differ or < 3 steps"),
                    ));
                }
                if m.via_step == 0 || m.via_step >= n - 1 {
                    return Err(invalid_plan(source, at("via_step outside 1..T-2")));
                }
                if m.grid.is_empty() || !m.grid.iter().all(|p| finite(p)) {
                    return Err(invalid_plan(source, at("grid empty or not finite")));
                }
                if !finite(&m.via_mean) || !m.via_std.iter().all(|v| v.is_finite() && *v >= 0.0) {
                    return Err(invalid_plan(
                        source,
                        at("via_mean / via_std not finite or σ < 0"),
                    ));
                }
                if m.bounds.len() != n || m.initial_q.len() != n {
                    return Err(invalid_plan(source, at("bounds / initial_q need T rows")));
                }
                for t in 0..n {
                    if m.bounds[t].len() != self.n_dofs || m.initial_q[t].len() != self.n_dofs {
                        return Err(invalid_plan(
                            source,
                            at(&format!("step {t}: not n_dofs values")),
                        ));
                    }
                    if !finite(&m.initial_q[t])
                        || !m.bounds[t].iter().all(|b| finite(b) && b[0] <= b[1])
                    {
                        return Err(invalid_plan(
                            source,
                            at(&format!("step {t}: a band is reversed or not finite")),
                        ));
                    }
                }
                if m.feature_steps.iter().any(|&t| t >= n) {
                    return Err(invalid_plan(source, at("feature step beyond T")));
                }
                m.template()
                    .map_err(|e| invalid_plan(source, at(&e.to_string())))?;
            }
        }
        Ok(())
    }

    /// Checks that the plan was made for `scene` (same resolved obstacles, walls, poses, robot).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when it was not.
    pub fn check_scene(&self, scene: &AdaptScene, source: &str) -> Result<()> {
        if self.scene != scene.fingerprint || self.n_dofs != scene.chain.n_dofs() {
            let name = self.scene["name"].as_str().unwrap_or("?");
            return Err(invalid_plan(
                source,
                format!(
                    "made for scene {name:?} with other obstacles, walls or poses than scene {:?}; \
                     run without --plan to make a plan for this scene",
                    scene.name
                ),
            ));
        }
        // The bands are (μ* ± 2σ*) ∩ limits when made: a band beyond the robot's hardware limits,
        // or a boundary configuration outside them, was not made by `plan` for this robot.
        let limits = scene.chain.limits();
        let inside = |q: &[f64]| q.iter().zip(limits).all(|(v, (lo, hi))| lo <= v && v <= hi);
        for (i, s) in self.segments.iter().enumerate() {
            if !inside(&s.start_q) || !inside(&s.end_q) {
                return Err(invalid_plan(
                    source,
                    format!("segment {i}: start_q / end_q outside the robot's joint limits"),
                ));
            }
            for m in s.modes.iter().filter(|m| m.excluded.is_none()) {
                for (t, band) in m.bounds.iter().enumerate() {
                    let bad = band
                        .iter()
                        .zip(limits)
                        .position(|(b, (lo, hi))| b[0] < *lo || b[1] > *hi);
                    if let Some(j) = bad {
                        return Err(invalid_plan(
                            source,
                            format!(
                                "segment {i} mode {}: step {t} joint {}: band {:?} beyond the \
                                 joint limits [{}, {}]",
                                m.mode.name(),
                                j + 1,
                                band[j],
                                limits[j].0,
                                limits[j].1
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

fn xyz(p: &Vector3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn describe(o: &Obstacle) -> String {
    match o {
        Obstacle::Cylinder(c) => format!(
            "cylinder at ({:.3}, {:.3}), radius {:.3} m, z {}–{} m",
            c.x, c.y, c.radius, c.z_min, c.z_max
        ),
        Obstacle::Sphere(s) => format!(
            "sphere at ({:.3}, {:.3}, {:.3}), radius {:.3} m",
            s.center.x, s.center.y, s.center.z, s.radius
        ),
        Obstacle::Box(b) => format!(
            "box at ({:.3}, {:.3}, {:.3})",
            b.center.x, b.center.y, b.center.z
        ),
    }
}

/// Reasons a task point cannot be used: inside an obstacle. `None` when clear.
fn point_inside(scene: &AdaptScene, what: &str, p: &Vector3<f64>) -> Option<String> {
    let probe = Capsule {
        a: *p,
        b: *p,
        radius: 0.0,
    };
    scene.obstacles.iter().enumerate().find_map(|(i, o)| {
        let d = distance_capsule_obstacle(&probe, o).distance;
        (d < 0.0).then(|| {
            format!(
                "the {what} ({:.3}, {:.3}, {:.3}) is {:.1} mm inside obstacle {i} ({})",
                p.x,
                p.y,
                p.z,
                -d * 1e3,
                describe(o)
            )
        })
    })
}

/// Seeded random initial guesses, uniform within the limits, tried for a boundary configuration
/// when the warm-started solution collides or does not converge.
const BOUNDARY_IK_CANDIDATES: usize = 64;
/// Further seeded guesses near the warm start (Gaussian, σ = [`BOUNDARY_NEAR_SIGMA_RAD`]).
const BOUNDARY_NEAR_CANDIDATES: usize = 32;
/// σ of the near candidates of a boundary configuration (rad).
const BOUNDARY_NEAR_SIGMA_RAD: f64 = 0.3;
/// Steps of the straight tool line along which a boundary configuration is tracked from the
/// previous one.
const BOUNDARY_TRACK_STEPS: usize = 24;

/// The warm start of a boundary configuration: the previous boundary configuration carried along
/// the straight tool line from the previous boundary pose to this one (positions interpolated,
/// orientations slerped) by warm-started IK, so that the configuration is the one a smooth motion
/// reaches and adjacent boundaries lie on one IK branch. A direct solve from the previous
/// configuration can land on another branch (several radians away in the null space), and every
/// trajectory between the two boundaries then has to swing the arm through that difference. When
/// the tracking fails at some step, the previous configuration itself.
fn tracked_warm_start(
    scene: &AdaptScene,
    from: (&Vector3<f64>, &UnitQuaternion<f64>),
    to: (&Vector3<f64>, &UnitQuaternion<f64>),
    q_from: &[f64],
) -> Result<Vec<f64>> {
    let mut solver = IkSolver::new(&scene.chain, IkOptions::default())?;
    let targets = (1..=BOUNDARY_TRACK_STEPS)
        .map(|i| {
            let s = i as f64 / BOUNDARY_TRACK_STEPS as f64;
            let p = from.0 + (to.0 - from.0) * s;
            IkTarget::pose_wxyz(xyz(&p), wxyz(&from.1.slerp(to.1, s)))
        })
        .collect::<Result<Vec<_>>>()?;
    let r = solver.solve_trajectory(&targets, q_from)?;
    Ok(match r.steps.last() {
        Some(last) if r.all_converged() => last.q.clone(),
        _ => q_from.to_vec(),
    })
}

/// Colliding IK solutions of a boundary pose from which the clearance ascent starts.
const BOUNDARY_ASCENT_STARTS: usize = 8;
/// Iterations of one clearance ascent.
const BOUNDARY_ASCENT_ITERATIONS: usize = 60;
/// Joint step of one ascent iteration (rad, along the normalised clearance gradient).
const BOUNDARY_ASCENT_STEP_RAD: f64 = 0.05;
/// Clearance the ascent aims for before the ground-truth check is asked (m).
const BOUNDARY_ASCENT_TARGET_M: f64 = 0.01;

/// Where a clearance ascent ended.
struct Ascent {
    q: Vec<f64>,
    clearance_m: f64,
}

/// The smallest whole-arm obstacle clearance of a configuration, and its ascent in the null
/// space of the tool pose.
struct ObstacleClearance<'a> {
    chain: &'a Chain,
    model: ArmClearance,
}

impl<'a> ObstacleClearance<'a> {
    fn new(scene: &'a AdaptScene) -> Result<Self> {
        Ok(ObstacleClearance {
            chain: &scene.chain,
            model: ArmClearance::new(scene.geometry.clone(), scene.obstacles.clone())?,
        })
    }

    /// Smallest clearance over every (moving link, obstacle) pair (m).
    fn min(&self, q: &[f64]) -> f64 {
        let mut kin = crate::robot::Kinematics::new(self.chain);
        self.chain.fk_into(q, &mut kin);
        let n_obs = self.model.obstacles().len();
        (0..self.model.links().len() * n_obs)
            .map(|i| self.model.closest(&kin, i / n_obs, i % n_obs).distance)
            .fold(f64::INFINITY, f64::min)
    }

    /// Gradient ascent of [`ObstacleClearance::min`] (central differences), each step followed
    /// by IK back onto `target` from the stepped configuration: the damped least-squares
    /// correction undoes the step's part in the task space, so what remains moves in the null
    /// space. Stops at [`BOUNDARY_ASCENT_TARGET_M`], when the IK fails, or after
    /// [`BOUNDARY_ASCENT_ITERATIONS`]; returns the final configuration and its clearance.
    fn ascend(&self, solver: &mut IkSolver<'_>, target: &IkTarget, q0: &[f64]) -> Result<Ascent> {
        let limits = self.chain.limits();
        let mut q = q0.to_vec();
        let mut c = self.min(&q);
        let h = 1e-4;
        for _ in 0..BOUNDARY_ASCENT_ITERATIONS {
            if c >= BOUNDARY_ASCENT_TARGET_M {
                break;
            }
            let mut g = vec![0.0; q.len()];
            let mut probe = q.clone();
            for k in 0..q.len() {
                probe[k] = q[k] + h;
                let up = self.min(&probe);
                probe[k] = q[k] - h;
                let down = self.min(&probe);
                probe[k] = q[k];
                g[k] = (up - down) / (2.0 * h);
            }
            let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(norm.is_finite() && norm > 1e-12) {
                break;
            }
            let stepped: Vec<f64> = q
                .iter()
                .zip(&g)
                .zip(limits)
                .map(|((v, gk), &(lo, hi))| {
                    (v + BOUNDARY_ASCENT_STEP_RAD * gk / norm).clamp(lo, hi)
                })
                .collect();
            let r = solver.solve(target, &stepped)?;
            if !r.converged() {
                break;
            }
            q = r.q;
            c = self.min(&q);
        }
        Ok(Ascent { q, clearance_m: c })
    }
}

/// IK of a boundary pose: the warm-started solution when it is clear of every obstacle (whole-arm
/// check); otherwise, of [`BOUNDARY_IK_CANDIDATES`] seeded starts, the clear solution nearest to
/// the warm start; when none is clear, the clear end of a null-space clearance ascent from the
/// least-colliding ones ([`ObstacleClearance::ascend`]). `Err(reason)` when no clear solution
/// is found.
fn boundary_configuration(
    scene: &AdaptScene,
    what: &str,
    p: &Vector3<f64>,
    o: &UnitQuaternion<f64>,
    initial: &[f64],
) -> Result<std::result::Result<Vec<f64>, String>> {
    use rand::{Rng, SeedableRng};
    let opts = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&scene.chain, opts)?;
    let target = IkTarget::pose_wxyz(xyz(p), wxyz(o))?;
    let check = |q: &[f64]| -> Result<crate::check::CheckReport> {
        let qm = DMatrix::from_fn(2, q.len(), |_, k| q[k]);
        check_trajectory(
            &CheckScene {
                chain: &scene.chain,
                geometry: &scene.geometry,
                obstacles: &scene.obstacles,
                walls: &scene.walls,
                start: *p,
                end: *p,
            },
            &JointTrajectory::new(vec![0.0, 1.0], qm)?,
            &CheckSettings::default(),
        )
    };
    let first = solver.solve(&target, initial)?;
    let mut first_violation = None;
    if first.converged() {
        let c = check(&first.q)?;
        if c.clear {
            return Ok(Ok(first.q));
        }
        first_violation = c.violations.first().cloned();
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x000a_da97);
    let limits = scene.chain.limits().to_vec();
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut any_converged = first.converged();
    let clearance = ObstacleClearance::new(scene)?;
    let mut colliding: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut best_ascent = f64::NEG_INFINITY;
    if first.converged() {
        colliding.push((clearance.min(&first.q), first.q.clone()));
    }
    let mut near_rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x000a_da98);
    for c in 0..BOUNDARY_IK_CANDIDATES + BOUNDARY_NEAR_CANDIDATES {
        let guess: Vec<f64> = if c >= BOUNDARY_IK_CANDIDATES {
            limits
                .iter()
                .zip(initial)
                .map(|(&(lo, hi), &q0)| {
                    let z: f64 = near_rng.sample(rand_distr::StandardNormal);
                    (q0 + BOUNDARY_NEAR_SIGMA_RAD * z).clamp(lo, hi)
                })
                .collect()
        } else {
            limits
                .iter()
                .map(|&(lo, hi)| {
                    let (lo, hi) = (lo.max(-std::f64::consts::PI), hi.min(std::f64::consts::PI));
                    lo + (hi - lo) * rng.random::<f64>()
                })
                .collect()
        };
        let r = solver.solve(&target, &guess)?;
        if !r.converged() {
            continue;
        }
        any_converged = true;
        let c = check(&r.q)?;
        if !c.clear {
            first_violation
                .get_or_insert_with(|| c.violations.first().cloned().unwrap_or_default());
            colliding.push((clearance.min(&r.q), r.q));
            continue;
        }
        let d: f64 = r.q.iter().zip(initial).map(|(a, b)| (a - b).powi(2)).sum();
        if best.as_ref().is_none_or(|b| d < b.0) {
            best = Some((d, r.q));
        }
    }
    if best.is_none() {
        // No sampled solution is clear: climb the obstacle clearance in the null space from
        // the least-colliding ones (the ascent keeps the tool pose by re-solving the IK).
        colliding.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (_, q0) in colliding.iter().take(BOUNDARY_ASCENT_STARTS) {
            let a = clearance.ascend(&mut solver, &target, q0)?;
            best_ascent = best_ascent.max(a.clearance_m);
            if a.clearance_m > 0.0 {
                let q = a.q;
                if check(&q)?.clear {
                    let d: f64 = q.iter().zip(initial).map(|(a, b)| (a - b).powi(2)).sum();
                    if best.as_ref().is_none_or(|b| d < b.0) {
                        best = Some((d, q));
                    }
                }
            }
        }
    }
    if let Some((_, q)) = best {
        return Ok(Ok(q));
    }
    let at = format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z);
    Ok(Err(if any_converged {
        format!(
            "the robot collides at the {what} pose {at} in every IK solution found ({} tried; \
             a null-space ascent of the obstacle clearance from the {} least-colliding ones \
             reached at best {:.1} mm): {}",
            BOUNDARY_IK_CANDIDATES + BOUNDARY_NEAR_CANDIDATES + 1,
            colliding.len().min(BOUNDARY_ASCENT_STARTS),
            best_ascent * 1e3,
            first_violation.unwrap_or_default()
        )
    } else {
        format!(
            "the {what} pose {at} is out of reach of the robot (best IK residual {:.1} mm, {:.3} rad)",
            first.position_error_m * 1e3,
            first.rotation_error_rad
        )
    }))
}

/// Runs the offline stage of Algorithm 2 on `scene` (see the module documentation): segments,
/// their shared boundary configurations, then every (segment, mode) in parallel.
///
/// # Errors
/// [`Error::NoSolution`] when the task has no safe movement before any mode is tried (the start
/// or end inside an obstacle or out of reach, no segment boundary); the errors of the
/// generaliser, IK, ProMP fit, Algorithm 1 and the check for bad inputs. Excluded modes are data
/// in the plan, not errors.
pub fn plan(
    scene: &AdaptScene,
    demos: &Demonstrations,
    opts: &AdaptOptions,
    observer: &dyn AdaptObserver,
) -> Result<Plan> {
    let clock = Instant::now();
    if opts.grid_per_axis < 2 {
        return Err(Error::invalid(
            "grid_per_axis",
            "needs at least 2 values per axis",
        ));
    }
    let (start, end) = (scene.start.position, scene.end.position);
    for (what, p) in [("start", &start), ("end", &end)] {
        if let Some(reason) = point_inside(scene, what, p) {
            return Err(Error::NoSolution(reason));
        }
    }
    let footprints = scene.footprints();
    let bounds = segments(&footprints, &start, &end, &scene.walls)?;
    observer.event(&AdaptEvent::Segments {
        n_segments: bounds.len(),
    });
    // Boundary orientations and configurations, in order (each warm-starts the next).
    let mut poses = vec![(start, scene.start.orientation, 0.0)];
    for b in &bounds {
        let o = scene
            .start
            .orientation
            .slerp(&scene.end.orientation, b.end_along);
        poses.push((b.end, o, b.end_along));
    }
    let mut configs: Vec<Vec<f64>> = Vec::with_capacity(poses.len());
    for (k, (p, o, _)) in poses.iter().enumerate() {
        let what = match k {
            0 => "start".to_string(),
            k if k == poses.len() - 1 => "end".to_string(),
            k => format!("boundary {k}"),
        };
        if k > 0 && k < poses.len() - 1 {
            if let Some(reason) = point_inside(scene, &what, p) {
                return Err(Error::NoSolution(reason));
            }
        }
        let initial = match configs.last() {
            None => scene.chain.home().to_vec(),
            Some(prev) => {
                let (p0, o0, _) = &poses[k - 1];
                tracked_warm_start(scene, (p0, o0), (p, o), prev)?
            }
        };
        match boundary_configuration(scene, &what, p, o, &initial)? {
            Ok(q) => configs.push(q),
            Err(reason) => return Err(Error::NoSolution(reason)),
        }
    }
    let jobs: Vec<(usize, Mode)> = (0..bounds.len())
        .flat_map(|s| Mode::ALL.into_iter().map(move |m| (s, m)))
        .collect();
    let done: Vec<ModePlan> = jobs
        .par_iter()
        .map(|&(s, mode)| {
            let b = &bounds[s];
            let ctx = ModeJob {
                scene,
                footprints: &footprints,
                obstacle: b.obstacle,
                start: b.start,
                end: b.end,
                orientations: (poses[s].1, poses[s + 1].1),
                q_start: &configs[s],
                q_end: &configs[s + 1],
                opts,
            };
            // A numerical failure of one mode (a fit without a Cholesky factor, an Algorithm 1
            // error) excludes that mode with the error as its reason; it is not the task's end.
            let attempt = |scale: f64| {
                prepare_mode(&ctx, mode, demos.get(mode), scale).unwrap_or_else(|e| {
                    let why = match e {
                        Error::NoSolution(m) => m,
                        other => format!("the ProMP fit failed: {other}"),
                    };
                    ModePlan::excluded(mode, format!("{}: {why}", mode.name()))
                })
            };
            let mut m = attempt(1.0);
            // The paper's remedy when its grid holds no safe trajectory ("increasing the
            // via-point number"): one retry with the grid's ranges doubled. Modes that cannot
            // pass for geometric reasons (above out of reach) are not retried.
            if m.excluded.is_some() && m.training.grid > 0 && WIDER_GRID_SCALE > 1.0 {
                let wider = attempt(WIDER_GRID_SCALE);
                if wider.excluded.is_none() {
                    m = wider;
                } else if let Some(r) = &mut m.excluded {
                    r.push_str(&format!(
                        "; also with the grid's ranges ×{WIDER_GRID_SCALE}"
                    ));
                }
            }
            observer.event(&AdaptEvent::ModeDone {
                segment: s,
                mode: &m,
            });
            m
        })
        .collect();
    let mut modes = done.into_iter();
    let segments = bounds
        .iter()
        .enumerate()
        .map(|(s, b)| {
            let modes: Vec<ModePlan> = modes.by_ref().take(Mode::ALL.len()).collect();
            SegmentPlan {
                index: s,
                obstacle: b.obstacle,
                start: xyz(&b.start),
                end: xyz(&b.end),
                start_orientation_wxyz: wxyz(&poses[s].1),
                end_orientation_wxyz: wxyz(&poses[s + 1].1),
                end_kind: b.end_kind,
                start_q: configs[s].clone(),
                end_q: configs[s + 1].clone(),
                offline_s: modes.iter().map(|m| m.offline_s).sum(),
                modes,
            }
        })
        .collect();
    let plan = Plan {
        format: PLAN_FORMAT.into(),
        version: PLAN_VERSION,
        scene: scene.fingerprint.clone(),
        robot: scene.chain.name().to_string(),
        n_dofs: scene.chain.n_dofs(),
        max_resamples: opts.max_resamples,
        segments,
        offline_s: clock.elapsed().as_secs_f64(),
    };
    plan.validate("made by plan()")?;
    Ok(plan)
}

/// Everything one (segment, mode) job needs.
struct ModeJob<'a> {
    scene: &'a AdaptScene,
    footprints: &'a [Cylinder],
    obstacle: usize,
    start: Vector3<f64>,
    end: Vector3<f64>,
    orientations: (UnitQuaternion<f64>, UnitQuaternion<f64>),
    q_start: &'a [f64],
    q_end: &'a [f64],
    opts: &'a AdaptOptions,
}

/// Scale of the via-point grid's ranges in the one retry of a mode the paper's grid excludes.
pub const WIDER_GRID_SCALE: f64 = 2.0;

fn prepare_mode(
    job: &ModeJob<'_>,
    mode: Mode,
    demo: &Trajectory,
    grid_scale: f64,
) -> Result<ModePlan> {
    let clock = Instant::now();
    let scene = job.scene;
    let name = mode.name();
    let fp = job.footprints[job.obstacle];
    let exclude = |reason: String| {
        let mut m = ModePlan::excluded(mode, reason);
        m.offline_s = clock.elapsed().as_secs_f64();
        Ok(m)
    };
    if mode == Mode::Above {
        let need = fp.z_max + ABOVE_MARGIN_M;
        let limit = wall_z_limit(&scene.walls);
        if !need.is_finite() {
            return exclude(format!(
                "above: obstacle {} has no top (unbounded)",
                job.obstacle
            ));
        }
        if need > limit {
            return exclude(format!(
                "above: obstacle top {:.2} m is out of reach (the tool point would need z ≥ {need:.2} m; the wall is at z = {limit:.3} m)",
                fp.z_max
            ));
        }
    }
    let template = template_from(
        demo,
        &job.start,
        &job.end,
        job.orientations.0,
        job.orientations.1,
    )?;
    let via_step = feature_step(&template)?;
    let grid = via_grid_scaled(
        mode,
        &fp,
        &template.positions[via_step],
        job.opts.grid_per_axis,
        grid_scale,
    );
    let learned = Template::from_trajectory(&template)?;
    let tools = grid
        .iter()
        .map(|v| {
            tool_trajectory(
                mode,
                job.footprints,
                &learned,
                &job.start,
                &job.end,
                job.orientations,
                via_step,
                v,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let ik_opts = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&scene.chain, ik_opts)?;
    let seg_scene = SegmentScene {
        chain: &scene.chain,
        geometry: &scene.geometry,
        obstacles: &scene.obstacles,
        walls: &scene.walls,
        start: job.start,
        end: job.end,
    };
    let set = joint_set(
        &mut solver,
        &seg_scene,
        &tools,
        &job.orientations.0,
        job.q_start,
        Some(job.q_end),
        &job.opts.tool_links,
        &job.opts.danger_links,
    )?;
    let training = TrainingCounts {
        grid: grid.len(),
        kept: set.joint_trajectories.len(),
        ik_failures: set.ik_failures,
        tool_unsafe: set.tool_unsafe,
        danger_link_hits: set.danger_link_hits,
    };
    if set.joint_trajectories.len() < 2 {
        let mut m = ModePlan::excluded(
            mode,
            format!(
                "{name}: only {} of {} grid trajectories survive IK ({} failed) and the tool filter ({} unsafe); a ProMP needs at least 2",
                training.kept, training.grid, training.ik_failures, training.tool_unsafe
            ),
        );
        m.training = training;
        m.offline_s = clock.elapsed().as_secs_f64();
        return Ok(m);
    }
    // A training set whose trajectories nearly coincide leaves Σ_w numerically singular at the
    // default ε; the ridge is raised (×100, at most twice) before giving up on the mode.
    let mut promp = None;
    let mut last_error = None;
    for scale in [1.0, 1e2, 1e4] {
        let fit = FitOptions {
            basis: Basis::new(job.opts.n_basis, FitOptions::default().basis.overlap)?,
            cov_regularization: job.opts.cov_regularization * scale,
            noise_floor: job.opts.noise_floor,
            ..FitOptions::default()
        };
        match ProMp::fit(
            &set.joint_trajectories,
            scene
                .chain
                .dof_names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            &fit,
        ) {
            Ok(p) => {
                promp = Some(p);
                break;
            }
            Err(e @ Error::NotPositiveDefinite { .. }) => last_error = Some(e),
            Err(e) => return Err(e),
        }
    }
    let Some(promp) = promp else {
        return Err(last_error.unwrap_or_else(|| Error::invalid("ProMP fit", "failed")));
    };
    let n_steps = template.len();
    let mut task = TaskConstraints::new(scene.chain.clone());
    let tool_frame = scene.chain.tool_frame();
    task.walls = scene
        .walls
        .iter()
        .map(|w| VirtualWall {
            frame: tool_frame,
            wall: *w,
        })
        .collect();
    let model = ArmClearance::new(scene.geometry.clone(), scene.obstacles.clone())?;
    task.repellers = Some(Repellers::with_witnesses(Arc::new(model), 0.0));
    let task = task.with_start_end(job.start, job.end, n_steps);
    // The bands come from the refitted ProMP (μ*_t, σ*_t of (μ_w*, Σ_w*)); when the refit fails
    // (a Σ_w* without a Cholesky factor), from Optimisation 1's per-step μ*_t, σ*_t directly (the
    // same Optimisation 1, repeated), with q_t⁰ = μ*_t, and the refit's error is recorded.
    let (mu, sigma, optimization, feature_steps) =
        match optimize_promp(&promp, &task, &job.opts.algorithm1, &job.opts.refit) {
            Ok(opt) => {
                let m = opt.promp.marginals_at(n_steps);
                let mu = DMatrix::from_fn(n_steps, scene.chain.n_dofs(), |t, k| m.mu[t][k]);
                let sigma = DMatrix::from_fn(n_steps, scene.chain.n_dofs(), |t, k| m.sigma[t][k]);
                let summary = summarize(
                    &opt.marginals,
                    opt.range_kept,
                    opt.time_s,
                    None,
                    Some(&opt.verification),
                );
                (mu, sigma, summary, opt.marginals.feature_steps)
            }
            Err(refit_error) => {
                let clock1 = Instant::now();
                let initial = initial_marginals(&promp)?;
                let sets = task.for_steps(&initial.mu, &initial.sigma)?;
                let constraints: Vec<StepConstraints<'_>> = sets
                    .iter()
                    .map(|s| StepConstraints::uniform(s as &dyn ConstraintSet, task.alpha))
                    .collect();
                let r = optimize_marginals(&initial, &constraints, &job.opts.algorithm1)
                    .map_err(|e| Error::NoSolution(format!("Algorithm 1: {e}")))?;
                let kept = range_kept(&initial, &r.marginals)?;
                let summary = summarize(
                    &r,
                    kept,
                    clock1.elapsed().as_secs_f64(),
                    Some(refit_error.to_string()),
                    None,
                );
                (
                    r.marginals.mu.clone(),
                    r.marginals.sigma.clone(),
                    summary,
                    r.feature_steps,
                )
            }
        };
    let hardware = scene.chain.limits();
    let n_dofs = scene.chain.n_dofs();
    let mut bands = vec![vec![[0.0; 2]; n_dofs]; n_steps];
    let mut initial = vec![vec![0.0; n_dofs]; n_steps];
    for t in 0..n_steps {
        for k in 0..n_dofs {
            let (mu, s) = (mu[(t, k)], sigma[(t, k)]);
            let (hw_lo, hw_hi) = hardware[k];
            let (mut lo, mut hi) = ((mu - 2.0 * s).max(hw_lo), (mu + 2.0 * s).min(hw_hi));
            if lo > hi {
                let c = mu.clamp(hw_lo, hw_hi);
                (lo, hi) = (c, c);
            }
            bands[t][k] = [lo, hi];
            initial[t][k] = mu.clamp(lo, hi);
        }
    }
    let (mean, std) = grid_gaussian(&grid);
    let mut m = ModePlan {
        mode,
        excluded: None,
        times_s: template.times_s.clone(),
        template_positions: template.positions.iter().map(xyz).collect(),
        template_orientations_wxyz: template
            .orientations
            .as_ref()
            .map(|o| o.iter().map(wxyz).collect())
            .unwrap_or_default(),
        via_step,
        grid: grid.iter().map(xyz).collect(),
        via_mean: xyz(&mean),
        via_std: xyz(&std),
        expected_cost: None,
        training,
        feature_steps,
        optimization,
        bounds: bands,
        initial_q: initial,
        sweep: Vec::new(),
        threshold: 0,
        separable: false,
        grid_false_accepts: 0,
        offline_s: 0.0,
        grid_scale,
    };
    // The sweep: every grid via-point executed as online, against the ground truth.
    let runtime = ModeRuntime::new(&m, n_dofs)?;
    for (tool, via) in tools.iter().zip(&grid) {
        let targets = ik_targets(tool, &job.orientations.0)?;
        let (sn, q) = bounded_ik(
            &mut solver,
            hardware,
            &targets,
            &runtime,
            job.q_start,
            job.q_end,
        )?;
        let (clear, min_clearance_m, violation, cost) = match &q {
            Some(q) => {
                let c = seg_scene.check(&tool.times_s, q)?;
                let min = min_clearance_of(&c, &scene_links(&scene.geometry));
                let cost = c
                    .clear
                    .then(|| inverse_efficiency(&tool.positions, q))
                    .flatten();
                (c.clear, Some(min), c.violations.first().cloned(), cost)
            }
            None => (
                false,
                None,
                Some("no joint solution at some step, even within the hardware limits".into()),
                None,
            ),
        };
        m.sweep.push(SweepPoint {
            via: xyz(via),
            success_number: sn,
            executable: q.is_some(),
            clear,
            min_clearance_m,
            violation,
            cost,
        });
    }
    match choose_threshold(&m.sweep, m.feature_steps.len()) {
        Some((threshold, separable, false_accepts)) => {
            m.threshold = threshold;
            m.separable = separable;
            m.grid_false_accepts = false_accepts;
            let (mean, std, cost) = sampling_gaussian(&m.sweep, threshold, &std);
            m.via_mean = xyz(&mean);
            m.via_std = xyz(&std);
            m.expected_cost = cost;
        }
        None => {
            let executable = m.sweep.iter().filter(|p| p.executable).count();
            let worst = m
                .sweep
                .iter()
                .filter_map(|p| p.min_clearance_m)
                .fold(f64::INFINITY, f64::min);
            let first = m
                .sweep
                .iter()
                .find_map(|p| p.violation.clone())
                .unwrap_or_default();
            let mut e = ModePlan::excluded(
                mode,
                format!(
                    "{name}: none of the {} grid via-points gave a trajectory that passes the ground-truth check ({executable} had a joint solution at every step; smallest obstacle clearance {:.1} mm; e.g. {first})",
                    m.sweep.len(),
                    worst * 1e3
                ),
            );
            e.training = m.training;
            e.feature_steps = m.feature_steps;
            e.sweep = m.sweep;
            m = e;
        }
    }
    m.offline_s = clock.elapsed().as_secs_f64();
    Ok(m)
}

/// 1/η (method.md §8) of a tool path and its joint trajectory (T × n_dofs); `None` when η is
/// undefined (no motion).
fn inverse_efficiency(positions: &[Vector3<f64>], q: &DMatrix<f64>) -> Option<f64> {
    let rows: Vec<nalgebra::DVector<f64>> = q
        .row_iter()
        .map(|r| nalgebra::DVector::from_iterator(r.len(), r.iter().copied()))
        .collect();
    crate::metrics::energy_efficiency(positions, &rows)
        .ok()
        .filter(|eta| *eta > 0.0)
        .map(|eta| 1.0 / eta)
}

/// Floor of the sampling Gaussian's σ, as a share of the grid's σ on each axis the grid varies:
/// online via-points keep exploring around the sampling set.
pub const SAMPLING_STD_FLOOR: f64 = 0.25;

/// The sampling Gaussian of a mode from its sweep (our reading of the paper's N(μ_xyz, σ_xyz),
/// which the paper fits to the grid): the sampling set is the swept via-points that reach the
/// `threshold` and pass the ground-truth check, of which the better half by cost (1/η, at
/// least one point); μ and σ are its mean and spread, σ at least [`SAMPLING_STD_FLOOR`] ×
/// `grid_std`. Sampling where the grid's executions were safe and efficient, rather than over
/// the whole grid, cuts resamples and detours (a grid whose safe points are few otherwise spends
/// most online attempts on via-points the sweep already saw fail). Returns (μ, σ, the sampling
/// set's mean cost); the grid's own Gaussian when no swept point qualifies.
pub fn sampling_gaussian(
    sweep: &[SweepPoint],
    threshold: usize,
    grid_std: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, Option<f64>) {
    let mut good: Vec<(f64, Vector3<f64>)> = sweep
        .iter()
        .filter(|p| p.clear && p.executable && p.success_number >= threshold)
        .map(|p| {
            (
                p.cost.unwrap_or(f64::INFINITY),
                Vector3::new(p.via[0], p.via[1], p.via[2]),
            )
        })
        .collect();
    if good.is_empty() {
        let grid: Vec<Vector3<f64>> = sweep
            .iter()
            .map(|p| Vector3::new(p.via[0], p.via[1], p.via[2]))
            .collect();
        let (mean, std) = grid_gaussian(&grid);
        return (mean, std, None);
    }
    good.sort_by(|a, b| a.0.total_cmp(&b.0));
    good.truncate(good.len().div_ceil(2));
    let points: Vec<Vector3<f64>> = good.iter().map(|g| g.1).collect();
    let (mean, std) = grid_gaussian(&points);
    let std = std.zip_map(grid_std, |s, g| s.max(SAMPLING_STD_FLOOR * g));
    let cost = good.iter().map(|g| g.0).sum::<f64>() / good.len() as f64;
    (mean, std, cost.is_finite().then_some(cost))
}

fn scene_links(geometry: &RobotGeometry) -> Vec<String> {
    geometry.links.iter().map(|l| l.name.clone()).collect()
}

/// (threshold, separable, swept false accepts), or `None` when no swept point passed the check.
fn choose_threshold(sweep: &[SweepPoint], n_feature: usize) -> Option<(usize, bool, usize)> {
    let counts = |tau: usize| {
        sweep
            .iter()
            .filter(|p| p.executable && p.success_number >= tau)
            .fold((0usize, 0usize), |(tp, fp), p| {
                if p.clear { (tp + 1, fp) } else { (tp, fp + 1) }
            })
    };
    if counts(0).0 == 0 {
        return None;
    }
    let top = n_feature.max(sweep.iter().map(|p| p.success_number).max().unwrap_or(0));
    if let Some(tau) = (0..=top).find(|&t| {
        let (tp, fp) = counts(t);
        tp > 0 && fp == 0
    }) {
        return Some((tau, true, 0));
    }
    // Not separable: the threshold with the most successes minus failures (larger on ties).
    let best = (0..=top).filter(|&t| counts(t).0 > 0).max_by_key(|&t| {
        let (tp, fp) = counts(t);
        (tp as i64 - fp as i64, t)
    })?;
    Some((best, false, counts(best).1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(sn: usize, clear: bool) -> SweepPoint {
        SweepPoint {
            via: [0.0; 3],
            success_number: sn,
            executable: true,
            clear,
            min_clearance_m: Some(0.0),
            violation: None,
            cost: None,
        }
    }

    #[test]
    fn sampling_gaussian_fits_the_cheaper_half_of_the_safe_sweep() {
        let at = |y: f64, clear: bool, sn: usize, cost: Option<f64>| SweepPoint {
            via: [0.4, y, 0.1],
            cost,
            ..point(sn, clear)
        };
        let sweep = [
            at(0.0, true, 3, Some(2.0)),
            at(0.1, true, 3, Some(3.0)),
            at(0.2, true, 3, Some(9.0)),
            at(0.3, true, 3, Some(8.0)),
            at(0.4, false, 3, None),
            at(0.5, true, 1, Some(1.0)),
        ];
        let grid_std = Vector3::new(0.0, 0.2, 0.0);
        let (mean, std, cost) = sampling_gaussian(&sweep, 2, &grid_std);
        // Safe and at the threshold: y 0, 0.1, 0.2, 0.3; the cheaper half: y 0 and 0.1.
        assert!((mean.y - 0.05).abs() < 1e-12, "{mean:?}");
        assert!((std.y - 0.05).abs() < 1e-12 && std.x == 0.0 && std.z == 0.0);
        assert!((cost.unwrap() - 2.5).abs() < 1e-12);
        // One point: σ is the floor on the varied axis.
        let (mean, std, _) = sampling_gaussian(&sweep[..1], 2, &grid_std);
        assert!(mean.y.abs() < 1e-12 && (std.y - SAMPLING_STD_FLOOR * 0.2).abs() < 1e-12);
        // Nothing safe: the grid's Gaussian and no cost.
        let (mean, _, cost) = sampling_gaussian(&sweep[4..5], 2, &grid_std);
        assert!((mean.y - 0.4).abs() < 1e-12 && cost.is_none());
    }

    #[test]
    fn threshold_separates_success_from_failure() {
        let sweep = [
            point(1, false),
            point(2, false),
            point(3, true),
            point(5, true),
        ];
        assert_eq!(choose_threshold(&sweep, 5), Some((3, true, 0)));
        let mixed = [
            point(2, true),
            point(4, false),
            point(4, true),
            point(5, true),
        ];
        assert_eq!(choose_threshold(&mixed, 5), Some((5, true, 0)));
        let inseparable = [point(5, false), point(5, true), point(5, true)];
        assert_eq!(choose_threshold(&inseparable, 5), Some((5, false, 1)));
        assert_eq!(choose_threshold(&[point(3, false)], 5), None);
    }
}
