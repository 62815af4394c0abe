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
//! some link inside an obstacle (seed 7: 10 of the 90 segment problems, link 6 each time), no
//! ProMP through the 1 mm waypoint meets that step's repeller, so the set is remade from clear
//! IK solutions of the same poses (the clear one nearest to the set's own, then one that clears
//! by [`tcpromp::adapt::plan::BOUNDARY_CLEARANCE_M`]; [`Problem::boundaries_remade`]).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | p_via | [`ProblemSpec::via_points`] | feature via-point set (m) |
//! | t_via | [`ProblemSpec::via_step`] | via-point step: argmax_t \|f_t\| of the template |
//! | q_t^(i) | [`Problem::joint_trajectories`] | IK of tool trajectory i (rad), T × 7 |
//! | (μ_w, Σ_w) | [`Problem::promp`] | initial ProMP over the joint trajectories |
//! | F_{k,t} | [`Problem::step_reports`] | moment-matched constraint probabilities |
//! | t_feature | [`Problem::feature_steps`] | steps where some F_{k,t} < α |

use crate::Result;
use crate::scenarios::{self, N_STEPS, WALL_Y, WALL_Z};
use nalgebra::{DMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;
use tcpromp::adapt::fine_tune::tool_trajectory;
use tcpromp::adapt::ik::{SegmentScene, joint_set};
use tcpromp::check::{CheckReport, CheckScene, CheckSettings, check_trajectory};
use tcpromp::constraints::{
    Repellers, StepProbabilities, TaskConstraints, VirtualWall, evaluate_steps,
};
use tcpromp::demo::{Mode, Trajectory};
use tcpromp::generalize::Template;
use tcpromp::geometry::{ArmClearance, Cylinder, Obstacle, RobotGeometry, Wall};
use tcpromp::promp::{Basis, FitOptions, ProMp};
use tcpromp::robot::{Chain, IkOptions, IkSolver, XARM7_HOME, xarm7_gripper};
use tcpromp::trajectory::JointTrajectory;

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
/// Links whose collisions the dangerous scene provokes (paper §4.2).
pub const DANGER_LINKS: [&str; 3] = ["link4", "link5", "link6"];
/// Links that make up the tool for the "tool-safe" filter.
pub const TOOL_LINKS: [&str; 2] = ["link7", "xarm_gripper_base_link"];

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
    /// some link inside an obstacle, so the set was remade from clear boundary configurations
    /// ([`BOUNDARY_IK_STARTS`] seeded IK starts per pose).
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
    /// Those of [`check_trajectory`] (bad shapes, NaN).
    pub fn check(&self, q: &DMatrix<f64>) -> Result<CheckReport> {
        let obstacles: Vec<Obstacle> = self
            .spec
            .obstacles
            .iter()
            .copied()
            .map(Obstacle::Cylinder)
            .collect();
        check_joint_trajectory(
            &self.chain,
            &self.geometry,
            &obstacles,
            &self.walls,
            &self.spec,
            q,
        )
    }
}

fn check_joint_trajectory(
    chain: &Chain,
    geometry: &RobotGeometry,
    obstacles: &[Obstacle],
    walls: &[Wall],
    spec: &ProblemSpec,
    q: &DMatrix<f64>,
) -> Result<CheckReport> {
    let scene = CheckScene {
        chain,
        geometry,
        obstacles,
        walls,
        start: spec.start,
        end: spec.end,
    };
    let times = spec.template.times_s.clone();
    let trajectory = JointTrajectory::new(times, q.clone())?;
    Ok(check_trajectory(
        &scene,
        &trajectory,
        &CheckSettings::default(),
    )?)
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

fn seeded(seed: u64, scenario: &str, configuration: usize) -> ChaCha8Rng {
    let tag = scenario.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    ChaCha8Rng::seed_from_u64(seed ^ tag ^ (configuration as u64).wrapping_mul(0x9e37_79b9))
}

fn jitter(rng: &mut ChaCha8Rng, half: f64) -> f64 {
    rng.random_range(-half..=half)
}

fn jitter3(rng: &mut ChaCha8Rng, half: f64) -> Vector3<f64> {
    Vector3::new(jitter(rng, half), jitter(rng, half), jitter(rng, half))
}

/// The mode of configuration `c` of the single-obstacle scenario: the three modes in turn.
pub fn single_mode(configuration: usize) -> Mode {
    Mode::ALL[configuration % Mode::ALL.len()]
}

/// The spec of configuration `configuration` of `scenario` (0 = nominal scene; others displace
/// the obstacles by up to [`VARY_OBSTACLE_M`] in x and y and the start and end by up to
/// [`VARY_ENDPOINT_M`] per axis, seeded by `seed`).
///
/// # Errors
/// [`tcpromp::Error::InvalidInput`] for an unknown scenario; those of the templates.
pub fn spec(
    scenario: &str,
    configuration: usize,
    seed: u64,
    opts: &BuildOptions,
) -> Result<ProblemSpec> {
    let mut rng = seeded(seed, scenario, configuration);
    let vary = configuration > 0;
    let d_obs = |rng: &mut ChaCha8Rng| {
        if vary {
            (jitter(rng, VARY_OBSTACLE_M), jitter(rng, VARY_OBSTACLE_M))
        } else {
            (0.0, 0.0)
        }
    };
    let d_end = |rng: &mut ChaCha8Rng| {
        if vary {
            jitter3(rng, VARY_ENDPOINT_M)
        } else {
            Vector3::zeros()
        }
    };
    if scenario == "single" {
        let mode = single_mode(configuration);
        let mut bottle = scenarios::bottle();
        let (dx, dy) = d_obs(&mut rng);
        bottle.x += dx;
        bottle.y += dy;
        let start = scenarios::single_start() + d_end(&mut rng);
        let end = scenarios::single_end() + d_end(&mut rng);
        let template = scenarios::template(mode, &start, &end)?;
        let via_step = Template::from_trajectory(&template)?
            .position
            .feature_step();
        let via_points = scenarios::single_via_grid_around(
            mode,
            &bottle,
            &template.positions[via_step],
            opts.grid_per_axis,
        );
        return Ok(ProblemSpec {
            scenario: scenario.into(),
            configuration,
            mode,
            obstacles: vec![bottle],
            start,
            end,
            via_step,
            template,
            via_points,
        });
    }
    let index = match scenario {
        "segment_1" => 0,
        "segment_2" => 1,
        "segment_3" => 2,
        other => {
            return Err(tcpromp::Error::invalid(
                "Table 4 scenario",
                format!("{other:?}; use one of {}", SCENARIOS.join(", ")),
            )
            .into());
        }
    };
    let mut obstacles = scenarios::three_obstacles();
    for o in &mut obstacles {
        let (dx, dy) = d_obs(&mut rng);
        o.x += dx;
        o.y += dy;
    }
    let start = scenarios::three_start() + d_end(&mut rng);
    let end = scenarios::three_end() + d_end(&mut rng);
    let seg =
        scenarios::segments_for(&obstacles, &start, &end, opts.segment_heights).swap_remove(index);
    let template = scenarios::template(seg.mode, &seg.start, &seg.end)?;
    let via_step = Template::from_trajectory(&template)?
        .position
        .feature_step();
    let via_points = seg
        .via_z
        .iter()
        .map(|z| Vector3::new(seg.via_xy[0], seg.via_xy[1], *z))
        .collect();
    Ok(ProblemSpec {
        scenario: scenario.into(),
        configuration,
        mode: seg.mode,
        obstacles: obstacles.to_vec(),
        start: seg.start,
        end: seg.end,
        via_step,
        template,
        via_points,
    })
}

pub use tcpromp::adapt::{
    ABOVE_MARGIN_M, FINE_TUNE_EXTRA_M, FINE_TUNE_ROUNDS, TOOL_SPHERE_RADIUS_M,
};

/// The generalised tool trajectories of a spec: one per via-point, exact variant, gripper down,
/// fine-tuned to keep the tool out of the obstacles' danger zones
/// ([`tcpromp::adapt::fine_tune::tool_trajectory`]).
///
/// # Errors
/// Those of the generaliser.
pub fn tool_trajectories(spec: &ProblemSpec) -> Result<Vec<Trajectory>> {
    let template = Template::from_trajectory(&spec.template)?;
    let q = scenarios::tool_orientation();
    spec.via_points
        .iter()
        .map(|p| {
            Ok(tool_trajectory(
                spec.mode,
                &spec.obstacles,
                &template,
                &spec.start,
                &spec.end,
                (q, q),
                spec.via_step,
                p,
            )?)
        })
        .collect()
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
    let obstacles: Vec<Obstacle> = spec
        .obstacles
        .iter()
        .copied()
        .map(Obstacle::Cylinder)
        .collect();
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
    // A boundary configuration inside an obstacle (every trajectory shares it) makes the
    // problem unsolvable: the waypoint pins the tool there, so no ProMP meets that step's
    // repeller. Remake the set from clear boundary configurations when one is found.
    let clearance = ArmClearance::new(geometry.clone(), obstacles.clone())?;
    let mut boundaries_remade = false;
    let mut set = set;
    for (q_start, q_end) in clear_boundaries(&chain, &clearance, &spec, &set)? {
        let remade = joint_set(
            &mut solver,
            &scene,
            &tools,
            &scenarios::tool_orientation(),
            &q_start,
            Some(&q_end),
            &names(&TOOL_LINKS),
            &names(&DANGER_LINKS),
        )?;
        if remade.joint_trajectories.len() >= 2 {
            boundaries_remade = true;
            set = remade;
            break;
        }
    }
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
    let mut task = TaskConstraints::new(chain.clone());
    let tool_frame = chain.tool_frame();
    task.walls = walls
        .iter()
        .map(|w| VirtualWall {
            frame: tool_frame,
            wall: *w,
        })
        .collect();
    let model = ArmClearance::new(geometry.clone(), obstacles)?;
    task.repellers = Some(Repellers::with_witnesses(Arc::new(model), 0.0));
    let task = task.with_start_end(spec.start, spec.end, N_STEPS);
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

/// Seeded IK starts (uniform in the joint limits) tried for a clear boundary configuration
/// when the IK set's own one has some link inside an obstacle.
pub const BOUNDARY_IK_STARTS: usize = 256;

/// Smallest signed clearance between any constrained link and any obstacle at `q` (m).
fn min_obstacle_clearance(chain: &Chain, model: &ArmClearance, q: &[f64]) -> f64 {
    let mut kin = tcpromp::robot::Kinematics::new(chain);
    chain.fk_into(q, &mut kin);
    let n_obs = model.obstacles().len();
    (0..model.links().len() * n_obs)
        .map(|i| model.closest(&kin, i / n_obs, i % n_obs).distance)
        .fold(f64::INFINITY, f64::min)
}

/// Candidate start and end configurations for the IK set when its own (row 0 and the last row
/// of the first trajectory, shared by all) put some link inside an obstacle, in the order to
/// try them: for each colliding one the clear IK solutions of [`clear_configurations`] (the
/// clear one nearest to the set's own, then the nearest that clears by
/// [`tcpromp::adapt::plan::BOUNDARY_CLEARANCE_M`]), a clear one kept as it is. Empty when both
/// are clear or when no clear solution is found (the problem then stays as it is, and its
/// passes end `Infeasible`).
fn clear_boundaries(
    chain: &Chain,
    model: &ArmClearance,
    spec: &ProblemSpec,
    set: &tcpromp::adapt::ik::JointSet,
) -> Result<Vec<(Vec<f64>, Vec<f64>)>> {
    let Some(first) = set.joint_trajectories.first() else {
        return Ok(Vec::new());
    };
    let q_start: Vec<f64> = first.row(0).iter().copied().collect();
    let q_end: Vec<f64> = first.row(first.nrows() - 1).iter().copied().collect();
    let start_clear = min_obstacle_clearance(chain, model, &q_start) >= 0.0;
    let end_clear = min_obstacle_clearance(chain, model, &q_end) >= 0.0;
    if start_clear && end_clear {
        return Ok(Vec::new());
    }
    let seed = (spec.configuration as u64).wrapping_mul(0x9e37_79b9);
    let candidates = |clear: bool, q: Vec<f64>, p: &Vector3<f64>, tag: u64| {
        if clear {
            Ok(vec![q])
        } else {
            clear_configurations(chain, model, p, &q, tag)
        }
    };
    let starts = candidates(start_clear, q_start, &spec.start, seed)?;
    let ends = candidates(end_clear, q_end, &spec.end, seed ^ 1)?;
    if starts.is_empty() || ends.is_empty() {
        return Ok(Vec::new());
    }
    let n = starts.len().max(ends.len());
    Ok((0..n)
        .map(|i| {
            (
                starts[i.min(starts.len() - 1)].clone(),
                ends[i.min(ends.len() - 1)].clone(),
            )
        })
        .collect())
}

/// Configurations of the tool pose (`p`, the scenes' gripper-down orientation) without any link
/// inside an obstacle, from the IK solutions from `near` and [`BOUNDARY_IK_STARTS`] seeded
/// starts: the clear one nearest to `near` (the trajectories' IK stays on `near`'s branch),
/// then, when it clears by less than [`tcpromp::adapt::plan::BOUNDARY_CLEARANCE_M`], the
/// nearest one that does (or the widest). Empty when none is clear.
fn clear_configurations(
    chain: &Chain,
    model: &ArmClearance,
    p: &Vector3<f64>,
    near: &[f64],
    seed: u64,
) -> Result<Vec<Vec<f64>>> {
    let wanted = tcpromp::adapt::plan::BOUNDARY_CLEARANCE_M;
    let mut solver = IkSolver::new(
        chain,
        IkOptions {
            max_iterations: 200,
            ..IkOptions::default()
        },
    )?;
    let o = scenarios::tool_orientation();
    let target = tcpromp::robot::IkTarget::pose_wxyz([p.x, p.y, p.z], [o.w, o.i, o.j, o.k])?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let limits = chain.limits().to_vec();
    // (clearance, squared distance to `near`, q) of the clear solutions.
    let mut clear: Vec<(f64, f64, Vec<f64>)> = Vec::new();
    for i in 0..=BOUNDARY_IK_STARTS {
        let start: Vec<f64> = if i == 0 {
            near.to_vec()
        } else {
            limits
                .iter()
                .map(|&(lo, hi)| rng.random_range(lo..=hi))
                .collect()
        };
        let r = solver.solve(&target, &start)?;
        if !r.converged() {
            continue;
        }
        let c = min_obstacle_clearance(chain, model, &r.q);
        if c > 0.0 {
            let d = r.q.iter().zip(near).map(|(a, b)| (a - b).powi(2)).sum();
            clear.push((c, d, r.q));
        }
    }
    clear.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut out = Vec::new();
    if let Some((c, _, q)) = clear.first() {
        out.push(q.clone());
        if *c < wanted {
            let wide = clear
                .iter()
                .find(|x| x.0 >= wanted)
                .or_else(|| clear.iter().max_by(|a, b| a.0.total_cmp(&b.0)));
            if let Some((_, _, q)) = wide {
                out.push(q.clone());
            }
        }
    }
    Ok(out)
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
