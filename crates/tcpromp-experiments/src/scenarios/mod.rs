//! The scenes and tasks of the generalisation experiments (Tables 2–3) and of the adaptation issue
//! that reuses them. Every number lives here, so a change is one edit. They match
//! `scenes/single_obstacle.toml` and `scenes/three_obstacles.toml`.
//!
//! World = robot base frame (`link_base`), metres. Tool orientation: gripper down,
//! quaternion (w,x,y,z) = (0, 1, 0, 0).
//!
//! * Single obstacle (paper §4.1): a water bottle, vertical cylinder at (0.40, 0.00), z 0–0.20,
//!   radius R_safe = 0.03623; start (0.25, 0, 0.10), end (0.55, 0, 0.10).
//!   Feature via-point grids at t_via = argmax_t |f_t| of each mode's template (method.md §7):
//!   above: X and Y within ±R_safe of the bottle axis, Z within ±0.1 m of the template; left/right:
//!   X fixed at the template's, Y and Z within ±0.1 m of the template; equal spacing.
//! * Three obstacles (paper §4.2, first definition): cylinders radius 0.033, z 0–0.40 at
//!   (0.28, −0.08), (0.40, −0.08), (0.52, −0.08); global start (0.20, −0.22, 0.12), end
//!   (0.60, −0.22, 0.12); mode `right` only. Segment boundaries at the x midway between
//!   neighbouring obstacles, on the global start–end line (to the right of the obstacles): the
//!   0.054 m gaps do not fit the gripper (its body capsule has radius 0.074 m) and passing above
//!   the 0.40 m obstacles is not the right mode (method.md §7). Per segment the feature via-point
//!   has fixed X (the obstacle's) and Y
//!   ([`SEGMENT_VIA_SIDE_M`] to the right of the obstacle axis) and Z swept over
//!   [`SEGMENT_VIA_Z_RANGE`] (paper §4.2: "we fixed the X- and Y-coordinates … and decreased the Z").

use nalgebra::{UnitQuaternion, Vector3};
use tcpromp::demo::synthetic::gripper_down;
use tcpromp::demo::{self, Mode, SyntheticDemonstrator, Trajectory};
use tcpromp::geometry::Cylinder;

/// Steps T of every template and generated trajectory.
pub const N_STEPS: usize = demo::DEFAULT_N_STEPS;
/// Seed of the shipped default demonstrations (`data/demos/<mode>.csv`).
pub const DEMO_SEED: u64 = 7;
/// Safe radius of the water bottle, m (paper: 36.23 mm).
pub const R_SAFE_M: f64 = 0.03623;
/// Half range of the via-point grids in Y and Z (and Z for `above`), m.
pub const VIA_HALF_RANGE_M: f64 = 0.1;
/// Distance of a segment's feature via-point to the right (−y) of its obstacle's axis, m.
pub const SEGMENT_VIA_SIDE_M: f64 = 0.12;
/// Z range swept by a segment's feature via-point, m.
pub const SEGMENT_VIA_Z_RANGE: (f64, f64) = (0.02, 0.22);

/// Virtual walls of both scenes in the base frame: y band, m (the paper's 0.1 < Y < 0.7 in a
/// table frame with table Y = base y + 0.4).
pub const WALL_Y: (f64, f64) = (-0.30, 0.30);
/// Virtual walls of both scenes: z band, m.
pub const WALL_Z: (f64, f64) = (0.01, 0.575);

/// The water bottle of the single-obstacle scene.
pub fn bottle() -> Cylinder {
    Cylinder {
        x: 0.40,
        y: 0.00,
        z_min: 0.0,
        z_max: 0.20,
        radius: R_SAFE_M,
    }
}

/// Start of the single-obstacle task, m.
pub fn single_start() -> Vector3<f64> {
    Vector3::new(0.25, 0.00, 0.10)
}

/// End of the single-obstacle task, m.
pub fn single_end() -> Vector3<f64> {
    Vector3::new(0.55, 0.00, 0.10)
}

/// Tool orientation of every task: gripper down.
pub fn tool_orientation() -> UnitQuaternion<f64> {
    gripper_down()
}

/// The three obstacles of the dangerous scene.
pub fn three_obstacles() -> [Cylinder; 3] {
    [0.28, 0.40, 0.52].map(|x| Cylinder {
        x,
        y: -0.08,
        z_min: 0.0,
        z_max: 0.40,
        radius: 0.033,
    })
}

/// Global start of the three-obstacle task, m.
pub fn three_start() -> Vector3<f64> {
    Vector3::new(0.20, -0.22, 0.12)
}

/// Global end of the three-obstacle task, m.
pub fn three_end() -> Vector3<f64> {
    Vector3::new(0.60, -0.22, 0.12)
}

/// One segment of the three-obstacle task.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// "segment_1" … "segment_3".
    pub name: String,
    /// The obstacle this segment passes.
    pub obstacle: Cylinder,
    /// Local start, m.
    pub start: Vector3<f64>,
    /// Local end, m.
    pub end: Vector3<f64>,
    /// Mode of the segment (always `right` here).
    pub mode: Mode,
    /// Fixed X and Y of the feature via-point, m.
    pub via_xy: [f64; 2],
    /// Z values of the feature via-point, m (equally spaced over [`SEGMENT_VIA_Z_RANGE`]).
    pub via_z: Vec<f64>,
}

/// The three segments, with `n_z` via-point heights each.
pub fn segments(n_z: usize) -> Vec<Segment> {
    segments_for(&three_obstacles(), &three_start(), &three_end(), n_z)
}

/// The segments of a (e.g. varied) three-obstacle task: one per obstacle, boundaries midway
/// between neighbouring obstacles at the start's height, via-points as in [`segments`].
pub fn segments_for(
    obstacles: &[Cylinder],
    start: &Vector3<f64>,
    end: &Vector3<f64>,
    n_z: usize,
) -> Vec<Segment> {
    let mut boundaries = vec![*start];
    for pair in obstacles.windows(2) {
        let x = (pair[0].x + pair[1].x) / 2.0;
        let s = if (end.x - start.x).abs() > 1e-12 {
            (x - start.x) / (end.x - start.x)
        } else {
            0.5
        };
        boundaries.push(start + s * (end - start));
    }
    boundaries.push(*end);
    obstacles
        .iter()
        .enumerate()
        .map(|(i, obstacle)| Segment {
            name: format!("segment_{}", i + 1),
            obstacle: *obstacle,
            start: boundaries[i],
            end: boundaries[i + 1],
            mode: Mode::Right,
            via_xy: [obstacle.x, obstacle.y - SEGMENT_VIA_SIDE_M],
            via_z: linspace(SEGMENT_VIA_Z_RANGE.0, SEGMENT_VIA_Z_RANGE.1, n_z),
        })
        .collect()
}

pub use tcpromp::adapt::grid::linspace;

/// The raw default demonstration of `mode` (what `tcpromp demo --mode MODE --seed 7` writes).
///
/// # Errors
/// Those of [`SyntheticDemonstrator::generate`].
pub fn raw_demonstration(mode: Mode) -> tcpromp::Result<Trajectory> {
    SyntheticDemonstrator::new(mode).generate(DEMO_SEED)
}

/// The demonstration of `mode` with the same seed and every tracking artefact scaled by
/// `noise_scale` (0: noise-free), prepared to [`N_STEPS`] steps. Used to separate the effect of
/// tracking noise from that of the method.
///
/// # Errors
/// Those of the demonstrator and of [`demo::prepare`].
pub fn demonstration_with_noise(mode: Mode, noise_scale: f64) -> tcpromp::Result<Trajectory> {
    prepared_demonstration(mode, noise_scale, N_STEPS)
}

/// Like [`demonstration_with_noise`], resampled to `n_steps` instead of [`N_STEPS`].
///
/// # Errors
/// Those of the demonstrator and of [`demo::prepare`].
pub fn prepared_demonstration(
    mode: Mode,
    noise_scale: f64,
    n_steps: usize,
) -> tcpromp::Result<Trajectory> {
    let demonstrator = SyntheticDemonstrator {
        noise_scale,
        ..SyntheticDemonstrator::new(mode)
    };
    demo::prepare(&demonstrator.generate(DEMO_SEED)?, n_steps)
}

/// The default demonstration of `mode`, prepared to [`N_STEPS`] steps.
///
/// # Errors
/// Those of the demonstrator and of [`demo::prepare`].
pub fn demonstration(mode: Mode) -> tcpromp::Result<Trajectory> {
    demo::prepare(&raw_demonstration(mode)?, N_STEPS)
}

/// The template of `mode` for a task from `start` to `end`: the demonstration generalised without
/// via-points and with the gripper-down orientation at both ends (paper §3.1).
///
/// # Errors
/// Those of [`demonstration`] and of the generaliser.
pub fn template(
    mode: Mode,
    start: &Vector3<f64>,
    end: &Vector3<f64>,
) -> tcpromp::Result<Trajectory> {
    template_from(&demonstration(mode)?, start, end)
}

/// The template of a given (prepared) demonstration for a task from `start` to `end`.
///
/// # Errors
/// Those of the generaliser.
pub fn template_from(
    demonstration: &Trajectory,
    start: &Vector3<f64>,
    end: &Vector3<f64>,
) -> tcpromp::Result<Trajectory> {
    tcpromp::adapt::grid::template_from(
        demonstration,
        start,
        end,
        tool_orientation(),
        tool_orientation(),
    )
}

/// The feature via-point grid of `mode` on the single-obstacle scene around `template_point`
/// (the template at t_via), `n` values per varied axis (method.md §7).
pub fn single_via_grid(mode: Mode, template_point: &Vector3<f64>, n: usize) -> Vec<Vector3<f64>> {
    single_via_grid_around(mode, &bottle(), template_point, n)
}

/// [`single_via_grid`] around a given (e.g. displaced) bottle `b`.
pub fn single_via_grid_around(
    mode: Mode,
    b: &Cylinder,
    template_point: &Vector3<f64>,
    n: usize,
) -> Vec<Vector3<f64>> {
    // The library's grid uses the obstacle's radius for the above grid; the bottle's is R_safe.
    tcpromp::adapt::grid::via_grid(mode, b, template_point, n)
}

/// The scenarios of the varied configurations (Tables 4–5, Figure 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VariedScenario {
    /// The three high hazardous obstacles (`scenes/three_obstacles.toml`, Figure 4).
    Hazardous,
    /// The nearly infinitely high bottle (`scenes/infinitely_high.toml`, Figure 5c).
    InfinitelyHigh,
    /// Varying relative positions: even configurations from `scenes/varying_between.toml`
    /// (Figure 5a), odd ones from `scenes/varying_above.toml` (Figure 5b).
    Varying,
}

impl VariedScenario {
    /// All three, in table order.
    pub const ALL: [VariedScenario; 3] = [
        VariedScenario::Hazardous,
        VariedScenario::InfinitelyHigh,
        VariedScenario::Varying,
    ];

    /// The name used in result files.
    pub fn name(self) -> &'static str {
        match self {
            VariedScenario::Hazardous => "hazardous",
            VariedScenario::InfinitelyHigh => "infinitely_high",
            VariedScenario::Varying => "varying",
        }
    }
}

/// Configurations per scenario in the paper's Tables 4–5.
pub const VARIED_CONFIGURATIONS: usize = 30;
/// Half range of the seeded obstacle displacement in x and y of a varied configuration (m).
pub const VARIED_OBSTACLE_M: f64 = 0.01;
/// Half range of the seeded start and end displacement per axis of a varied configuration (m).
pub const VARIED_ENDPOINT_M: f64 = 0.01;

/// Draws of one varied configuration at most: a draw whose start or end pose has no
/// collision-free robot configuration at all ([`pose_has_free_configuration`]) is a task nobody
/// can solve, not a test of a method, and is drawn again from the same seeded stream.
pub const MAX_VARIED_DRAWS: usize = 8;
/// Seeded uniform IK starts of the feasibility probe of one pose.
pub const FEASIBILITY_PROBE_STARTS: usize = 512;

/// A varied configuration and the draws it replaced.
#[derive(Debug, Clone)]
pub struct VariedDraw {
    /// The configuration's scene.
    pub scene: tcpromp::scene::Scene,
    /// Why each earlier draw was rejected (empty: the first draw was kept). When all
    /// [`MAX_VARIED_DRAWS`] draws are rejected, the last one is returned as it is, and has
    /// [`MAX_VARIED_DRAWS`] reasons here.
    pub rejected: Vec<String>,
}

/// Configuration `configuration` of `scenario`: the shipped scene with every obstacle moved by up
/// to [`VARIED_OBSTACLE_M`] in x and y and the start and end by up to [`VARIED_ENDPOINT_M`] per
/// axis, uniformly, seeded by (`seed`, scenario, configuration) with ChaCha8. Configuration 0
/// (and 1 for [`VariedScenario::Varying`]) is the shipped scene itself. See [`varied_draw`] for
/// the draws that are rejected as unsolvable.
///
/// # Errors
/// Those of the scene parser (the shipped files are compiled in, so none in practice).
pub fn varied_scene(
    scenario: VariedScenario,
    configuration: usize,
    seed: u64,
) -> tcpromp::Result<tcpromp::scene::Scene> {
    Ok(varied_draw(scenario, configuration, seed)?.scene)
}

/// [`varied_scene`] with the draws it rejected: a draw is redrawn (up to [`MAX_VARIED_DRAWS`]
/// draws) when its start or end pose has no collision-free configuration
/// ([`pose_has_free_configuration`]). That is a property of the drawn scene alone: 1 cm moves of
/// the 1 m bottle and the end can leave no arm configuration at the end pose that clears the
/// bottle, and such a task would count against every method alike.
///
/// # Errors
/// Those of the scene parser, of the robot model and of IK.
pub fn varied_draw(
    scenario: VariedScenario,
    configuration: usize,
    seed: u64,
) -> tcpromp::Result<VariedDraw> {
    use rand::{Rng, SeedableRng};
    let (text, file) = match (scenario, configuration % 2) {
        (VariedScenario::Hazardous, _) => (
            include_str!("../../../../scenes/three_obstacles.toml"),
            "three_obstacles.toml",
        ),
        (VariedScenario::InfinitelyHigh, _) => (
            include_str!("../../../../scenes/infinitely_high.toml"),
            "infinitely_high.toml",
        ),
        (VariedScenario::Varying, 0) => (
            include_str!("../../../../scenes/varying_between.toml"),
            "varying_between.toml",
        ),
        (VariedScenario::Varying, _) => (
            include_str!("../../../../scenes/varying_above.toml"),
            "varying_above.toml",
        ),
    };
    let nominal_scene =
        tcpromp::scene::Scene::from_toml_str(text, file, std::path::Path::new("."))?;
    let nominal = match scenario {
        VariedScenario::Varying => configuration < 2,
        _ => configuration == 0,
    };
    if nominal {
        return Ok(VariedDraw {
            scene: nominal_scene,
            rejected: Vec::new(),
        });
    }
    let tag = scenario
        .name()
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
        });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
        seed ^ tag ^ (configuration as u64).wrapping_mul(0x9e37_79b9),
    );
    let mut rejected = Vec::new();
    loop {
        let mut scene = nominal_scene.clone();
        let mut j = |h: f64| rng.random_range(-h..=h);
        for o in &mut scene.obstacles {
            let (dx, dy) = (j(VARIED_OBSTACLE_M), j(VARIED_OBSTACLE_M));
            match o {
                tcpromp::geometry::Obstacle::Cylinder(c) => {
                    c.x += dx;
                    c.y += dy;
                }
                tcpromp::geometry::Obstacle::Sphere(s) => s.center += Vector3::new(dx, dy, 0.0),
                tcpromp::geometry::Obstacle::Box(b) => b.center += Vector3::new(dx, dy, 0.0),
            }
        }
        for pose in [&mut scene.start, &mut scene.end].into_iter().flatten() {
            pose.position += Vector3::new(
                j(VARIED_ENDPOINT_M),
                j(VARIED_ENDPOINT_M),
                j(VARIED_ENDPOINT_M),
            );
        }
        scene.name = format!("{}_{configuration}", scene.name);
        let mut why = None;
        for (what, pose) in [("start", scene.start), ("end", scene.end)] {
            if let Some(pose) = pose {
                if let Err(reason) = pose_has_free_configuration(&scene, &pose)? {
                    why = Some(format!("draw {}: the {what} pose {reason}", rejected.len()));
                    break;
                }
            }
        }
        match why {
            None => return Ok(VariedDraw { scene, rejected }),
            Some(reason) => {
                rejected.push(reason);
                if rejected.len() >= MAX_VARIED_DRAWS {
                    return Ok(VariedDraw { scene, rejected });
                }
            }
        }
    }
}

/// Whether some robot configuration reaches `pose` (the tool frame) and passes the ground-truth
/// check there (the validity checker's verdict: joint limits, walls, every link clear of every
/// obstacle, no self-collision). A brute-force probe independent of Algorithm 2's own search:
/// [`FEASIBILITY_PROBE_STARTS`] seeded uniform IK starts, stopping at the first valid solution.
/// `Ok(Err(reason))` when none of them is valid, with the best obstacle clearance reached.
///
/// # Errors
/// Those of the robot model (a scene whose robot has no capsules) and of IK.
pub fn pose_has_free_configuration(
    scene: &tcpromp::scene::Scene,
    pose: &tcpromp::scene::TaskPose,
) -> tcpromp::Result<std::result::Result<(), String>> {
    use rand::SeedableRng;
    let chain = scene.chain()?;
    let geometry = tcpromp::geometry::RobotGeometry::xarm7(&chain)?;
    let p = pose.position;
    let o = pose.orientation;
    let target = tcpromp::robot::IkTarget::pose_wxyz([p.x, p.y, p.z], [o.w, o.i, o.j, o.k])?;
    let mut solver = tcpromp::robot::IkSolver::new(
        &chain,
        tcpromp::robot::IkOptions {
            max_iterations: 200,
            ..Default::default()
        },
    )?;
    let check_scene = tcpromp::check::CheckScene {
        chain: &chain,
        geometry: &geometry,
        obstacles: &scene.obstacles,
        walls: &scene.walls,
        start: p,
        end: p,
    };
    let mut validity =
        tcpromp::check::validity::ValidityChecker::new(&check_scene, &Default::default())?;
    let arm = tcpromp::geometry::ArmClearance::new(geometry.clone(), scene.obstacles.clone())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed_f1ee);
    let limits = chain.limits().to_vec();
    let (mut converged, mut best) = (0usize, f64::NEG_INFINITY);
    for _ in 0..FEASIBILITY_PROBE_STARTS {
        let guess = tcpromp::robot::random_start(&limits, &mut rng);
        let r = solver.solve(&target, &guess)?;
        if !r.converged() {
            continue;
        }
        converged += 1;
        if validity.is_valid(&r.q) {
            return Ok(Ok(()));
        }
        best = best.max(tcpromp::adapt::plan::boundary::min_obstacle_clearance(
            &chain, &arm, &r.q,
        ));
    }
    Ok(Err(format!(
        "({:.3}, {:.3}, {:.3}) has no collision-free configuration: {converged} of \
         {FEASIBILITY_PROBE_STARTS} seeded IK starts converged, none valid (best obstacle \
         clearance {:.1} mm)",
        p.x,
        p.y,
        p.z,
        best * 1e3
    )))
}

#[cfg(test)]
mod tests;
