//! The problem set of Table 4 (paper §4.1–§4.3.2, method.md §6–§7): initial joint-space ProMPs
//! learned from IK of generalised tool trajectories, with their task constraints and feature
//! steps, for the single-obstacle scene and the three segments of the three-obstacle scene.
//!
//! One problem per configuration: the via-point grid ([`crate::scenarios`]) is generalised from
//! the mode's template (exact via-point variant, T = 30, gripper down), every tool trajectory is
//! solved by warm-started trajectory IK within the hardware limits (trajectories whose IK fails
//! at some step are dropped and counted), trajectories whose tool (gripper or link 7) touches an
//! obstacle are dropped and counted (the paper's sets are collision-free for the tool), a ProMP
//! (K = 35) is fitted to the joint trajectories, and the task constraints are built: learned
//! joint ranges, start/end waypoints (d = 1 mm), the scene's four walls on the tool point and
//! repellers of links 1–7 and the gripper against every obstacle. Configurations vary the
//! obstacle positions and the start and end points (seeded), as the paper did.
//!
//! Every trajectory shares the first one's start and end configurations. When one of them has
//! some link inside an obstacle, no ProMP through the 1 mm waypoint meets that step's repeller,
//! so it is made again by Algorithm 2's boundary search and the set is solved again
//! ([`boundary`], [`Problem::boundaries_remade`]).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | p_via | [`ProblemSpec::via_points`] | feature via-point set (m) |
//! | t_via | [`ProblemSpec::via_step`] | via-point step: argmax_t \|f_t\| of the template |
//! | q_t^(i) | [`Problem::joint_trajectories`] | IK of tool trajectory i (rad), T × 7 |
//! | (μ_w, Σ_w) | [`Problem::promp`] | initial ProMP over the joint trajectories |
//! | F_{k,t} | [`Problem::step_reports`] | moment-matched constraint probabilities |
//! | t_feature | [`Problem::feature_steps`] | steps where some F_{k,t} < α |
//!
//! | file | what |
//! |---|---|
//! | `mod` | the problem, its build (IK set, ProMP, constraints, feature steps), the ground-truth check |
//! | [`configuration`] | scene configurations, templates, via-point sets, tool trajectories |
//! | [`boundary`] | the shared start and end configurations, widened when thin |

use crate::Result;
use crate::scenarios::{self, N_STEPS, WALL_Y, WALL_Z};
use nalgebra::{DMatrix, Vector3};
use std::sync::Arc;
use tcpromp::adapt::ik::{SegmentScene, joint_set};
use tcpromp::check::CheckReport;
use tcpromp::constraints::{StepProbabilities, TaskConstraints, evaluate_steps};
use tcpromp::demo::{Mode, Trajectory};
use tcpromp::geometry::{Cylinder, Obstacle, RobotGeometry, Wall};
use tcpromp::promp::{Basis, FitOptions, ProMp};
use tcpromp::robot::{Chain, IkOptions, IkSolver, XARM7_HOME, xarm7_gripper};

pub mod boundary;
pub mod configuration;

pub use configuration::{single_mode, spec, tool_trajectories};
pub use tcpromp::adapt::{
    ABOVE_MARGIN_M, FINE_TUNE_EXTRA_M, FINE_TUNE_ROUNDS, TOOL_SPHERE_RADIUS_M,
};

/// Basis functions per joint of the initial ProMPs (paper §4.1).
pub const DEFAULT_N_BASIS: usize = 35;
/// Grid values per varied axis of the single-obstacle via-point grids (above: n³, left/right: n²).
pub const SINGLE_GRID_PER_AXIS: usize = 4;
/// Via-point heights per segment.
pub const SEGMENT_HEIGHTS: usize = 15;
/// Half range of the seeded obstacle displacement in x and y (m).
pub const VARY_OBSTACLE_M: f64 = 0.01;
/// Half range of the seeded start and end displacement in x, y and z (m).
pub const VARY_ENDPOINT_M: f64 = 0.01;
/// ε on the diagonal of Σ_w (rad²). The fit's default (1e-6, σ floor ≈ 0.7 mrad) alone moves
/// the tool by about 1 mm at the ±2σ corners, so the start and end waypoints (d = 1 mm) would be
/// violated by the regulariser rather than by the demonstrations; 1e-9 (σ floor ≈ 0.02 mrad)
/// keeps Σ_w positive definite without that.
pub const DEFAULT_COV_REGULARIZATION: f64 = 1e-9;
/// Floor of Σ_n (rad²), for the same reason (σ_n ≥ 0.03 mrad).
pub const DEFAULT_NOISE_FLOOR: f64 = 1e-9;
/// Names of the four scenarios, in table order.
pub const SCENARIOS: [&str; 4] = ["single", "segment_1", "segment_2", "segment_3"];
/// Links whose collisions the dangerous scene provokes (paper §4.2), and the links that make up
/// the tool for the "tool-safe" filter: Algorithm 2's.
pub use tcpromp::adapt::{XARM7_DANGER_LINKS as DANGER_LINKS, XARM7_TOOL_LINKS as TOOL_LINKS};

/// What defines one problem: a scene configuration and a via-point set.
#[derive(Debug, Clone, PartialEq)]
pub struct ProblemSpec {
    /// "single", "segment_1", "segment_2" or "segment_3".
    pub scenario: String,
    /// Configuration index (0 = the nominal scene).
    pub configuration: usize,
    /// Mode of the demonstration.
    pub mode: Mode,
    /// Every obstacle of the scene (a segment is constrained against all three).
    pub obstacles: Vec<Cylinder>,
    /// Start of the (local) task, m.
    pub start: Vector3<f64>,
    /// End of the (local) task, m.
    pub end: Vector3<f64>,
    /// The via-point step t_via.
    pub via_step: usize,
    /// The template: the mode's demonstration generalised to start and end.
    pub template: Trajectory,
    /// The feature via-point set.
    pub via_points: Vec<Vector3<f64>>,
}

/// Settings of the problem builder.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// Basis functions per joint.
    pub n_basis: usize,
    /// Grid values per axis (single obstacle).
    pub grid_per_axis: usize,
    /// Via-point heights per segment.
    pub segment_heights: usize,
    /// ε added to the diagonal of Σ_w (rad²); see [`DEFAULT_COV_REGULARIZATION`].
    pub cov_regularization: f64,
    /// Floor of the observation-noise variance Σ_n (rad²); see [`DEFAULT_NOISE_FLOOR`].
    pub noise_floor: f64,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            n_basis: DEFAULT_N_BASIS,
            grid_per_axis: SINGLE_GRID_PER_AXIS,
            segment_heights: SEGMENT_HEIGHTS,
            cov_regularization: DEFAULT_COV_REGULARIZATION,
            noise_floor: DEFAULT_NOISE_FLOOR,
        }
    }
}

/// One problem of Table 4, ready for Algorithm 1 and ref. \[22\].
#[derive(Debug, Clone)]
pub struct Problem {
    /// Its definition.
    pub spec: ProblemSpec,
    /// The robot (xArm7 with gripper).
    pub chain: Arc<Chain>,
    /// Its capsules.
    pub geometry: RobotGeometry,
    /// The scene's walls (world frame).
    pub walls: Vec<Wall>,
    /// The kept tool trajectories (IK succeeded, tool clear of the obstacles).
    pub tool_trajectories: Vec<Trajectory>,
    /// Their joint trajectories, T × 7 each.
    pub joint_trajectories: Vec<DMatrix<f64>>,
    /// Trajectories dropped because IK failed at some step.
    pub ik_failures: usize,
    /// Trajectories dropped because the tool (gripper or link 7) touches an obstacle.
    pub tool_unsafe: usize,
    /// Kept trajectories on which some link 4–6 hits an obstacle (ground-truth check).
    pub danger_link_hits: usize,
    /// Whether the first IK set's start or end configuration (shared by every trajectory) had
    /// some link inside an obstacle, so the set was remade between clear boundary
    /// configurations ([`boundary`]).
    pub boundaries_remade: bool,
    /// Largest IK position error over the kept trajectories (m).
    pub ik_max_position_error_m: f64,
    /// Largest IK rotation error over the kept trajectories (rad).
    pub ik_max_rotation_error_rad: f64,
    /// The initial ProMP.
    pub promp: ProMp,
    /// Every constraint of the task.
    pub task: TaskConstraints,
    /// Per-step probabilities at the initial marginals.
    pub step_reports: Vec<StepProbabilities>,
    /// Steps where some constraint is below α.
    pub feature_steps: Vec<usize>,
    /// Feature steps where a repeller of links 4–6 is below α.
    pub danger_feature_steps: Vec<usize>,
}

impl Problem {
    /// The ground-truth check (method.md §7) of a T × 7 joint trajectory on this problem's scene.
    ///
    /// # Errors
    /// Those of [`SegmentScene::check`] (bad shapes, NaN).
    pub fn check(&self, q: &DMatrix<f64>) -> Result<CheckReport> {
        let obstacles = self.spec.obstacles();
        let scene = SegmentScene {
            chain: &self.chain,
            geometry: &self.geometry,
            obstacles: &obstacles,
            walls: &self.walls,
            start: self.spec.start,
            end: self.spec.end,
        };
        Ok(scene.check(&self.spec.template.times_s, q)?)
    }
}

impl ProblemSpec {
    /// The scene's obstacles as the geometry's [`Obstacle`]s.
    pub fn obstacles(&self) -> Vec<Obstacle> {
        self.obstacles
            .iter()
            .copied()
            .map(Obstacle::Cylinder)
            .collect()
    }
}

/// The four walls of both scenes in the base frame (method.md units section).
pub fn scene_walls() -> Result<Vec<Wall>> {
    Ok(vec![
        Wall::new(Vector3::y(), WALL_Y.1)?,
        Wall::new(-Vector3::y(), -WALL_Y.0)?,
        Wall::new(Vector3::z(), WALL_Z.1)?,
        Wall::new(-Vector3::z(), -WALL_Z.0)?,
    ])
}

/// Builds the problem of a spec (see the module documentation).
///
/// # Errors
/// [`tcpromp::Error::NoSolution`] when fewer than two trajectories survive IK and the tool
/// filter; those of the generaliser, IK, ProMP fit and constraints.
pub fn build(spec: ProblemSpec, opts: &BuildOptions) -> Result<Problem> {
    let chain = Arc::new(xarm7_gripper());
    let geometry = RobotGeometry::xarm7(&chain)?;
    let walls = scene_walls()?;
    let obstacles = spec.obstacles();
    let tools = tool_trajectories(&spec)?;
    let ik_options = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&chain, ik_options)?;
    let names = |l: &[&str]| l.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let scene = SegmentScene {
        chain: &chain,
        geometry: &geometry,
        obstacles: &obstacles,
        walls: &walls,
        start: spec.start,
        end: spec.end,
    };
    // Warm start: the first trajectory from the home pose; every later one starts from the first
    // one's start solution and is pulled towards its end solution, so all trajectories lie on one
    // IK branch and share their end configurations.
    let set = joint_set(
        &mut solver,
        &scene,
        &tools,
        &scenarios::tool_orientation(),
        &XARM7_HOME,
        None,
        &names(&TOOL_LINKS),
        &names(&DANGER_LINKS),
    )?;
    // A shared boundary configuration inside an obstacle is made again (see `boundary`).
    let (set, boundaries_remade) = boundary::widened(&mut solver, &scene, &tools, set)?;
    let (ik_failures, tool_unsafe, danger_link_hits) =
        (set.ik_failures, set.tool_unsafe, set.danger_link_hits);
    let (max_pos, max_rot) = (set.ik_max_position_error_m, set.ik_max_rotation_error_rad);
    let kept_tools: Vec<Trajectory> = set.kept.iter().map(|&i| tools[i].clone()).collect();
    let joints = set.joint_trajectories;
    if joints.len() < 2 {
        return Err(tcpromp::Error::NoSolution(format!(
            "{} configuration {}: only {} of {} tool trajectories survive IK ({ik_failures} failed) and the tool filter ({tool_unsafe} unsafe); a ProMP needs at least 2",
            spec.scenario,
            spec.configuration,
            joints.len(),
            spec.via_points.len()
        ))
        .into());
    }
    let fit = FitOptions {
        basis: Basis::new(opts.n_basis, FitOptions::default().basis.overlap)?,
        cov_regularization: opts.cov_regularization,
        noise_floor: opts.noise_floor,
        ..FitOptions::default()
    };
    let promp = ProMp::fit(
        &joints,
        chain.dof_names().iter().map(|s| s.to_string()).collect(),
        &fit,
    )?;
    let task = TaskConstraints::with_tool_walls(chain.clone(), &walls)
        .with_clearance(geometry.clone(), obstacles, 0.0)?
        .with_start_end(spec.start, spec.end, N_STEPS);
    let step_reports = evaluate_steps(&task, &promp.marginals())?;
    let feature_steps: Vec<usize> = step_reports
        .iter()
        .filter(|r| !r.violated.is_empty())
        .map(|r| r.step)
        .collect();
    let danger_feature_steps = step_reports
        .iter()
        .filter(|r| {
            r.violated.iter().any(|&j| {
                let l = &r.labels[j];
                DANGER_LINKS.iter().any(|n| l.contains(&format!("{n}/")))
            })
        })
        .map(|r| r.step)
        .collect();
    Ok(Problem {
        boundaries_remade,
        spec,
        chain,
        geometry,
        walls,
        tool_trajectories: kept_tools,
        joint_trajectories: joints,
        ik_failures,
        tool_unsafe,
        danger_link_hits,
        ik_max_position_error_m: max_pos,
        ik_max_rotation_error_rad: max_rot,
        promp,
        task,
        step_reports,
        feature_steps,
        danger_feature_steps,
    })
}

/// The problems of `scenario` for configurations `0..n_configurations`.
///
/// # Errors
/// As [`spec`] and [`build`].
pub fn problems(
    scenario: &str,
    n_configurations: usize,
    seed: u64,
    opts: &BuildOptions,
) -> Result<Vec<Problem>> {
    (0..n_configurations)
        .map(|c| build(spec(scenario, c, seed, opts)?, opts))
        .collect()
}
