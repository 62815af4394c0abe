#![allow(dead_code)] // each includer uses a part
//! A segment-like robot problem for Algorithm 1's tests and benchmarks: the three-obstacle scene,
//! a joint-space ProMP learned by IK from `N_TRAJECTORIES` tool paths that pass beside the
//! obstacles (the tool stays clear; the arm's links come close), and the scene's constraints.

use nalgebra::DMatrix;
use tcpromp::constraints::{ConstraintSet, StepConstraints as StepSet, TaskConstraints};
use tcpromp::optimize::{Marginals, StepConstraints};
use tcpromp::promp::{FitOptions, ProMp};
use tcpromp::robot::{IkOptions, IkSolver, IkTarget, xarm7_gripper};
use tcpromp::scene::Scene;

/// Steps of the ProMP (method.md §1: T = 30).
pub const N_STEPS: usize = 30;
/// Tool paths the ProMP is learned from.
pub const N_TRAJECTORIES: usize = 10;

/// The scene file of the workspace.
pub fn scene_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/three_obstacles.toml")
}

/// The ProMP and the task constraints of the segment problem; `y_offset_m` moves every tool
/// path towards the obstacles (larger: more feature steps).
pub fn segment(y_offset_m: f64) -> (ProMp, TaskConstraints) {
    let scene = Scene::load(&scene_path()).expect("scenes/three_obstacles.toml loads");
    let chain = xarm7_gripper();
    let mut ik = IkSolver::new(&chain, IkOptions::default()).expect("IK solver");
    let (start, end) = (scene.start.expect("start"), scene.end.expect("end"));
    let (p0, p1) = (start.position, end.position);
    let q_wxyz = [0.0, 1.0, 0.0, 0.0];
    let mut trajectories = Vec::new();
    let mut initial = chain.home().to_vec();
    for i in 0..N_TRAJECTORIES {
        let u = i as f64 / (N_TRAJECTORIES - 1) as f64;
        let (dy, dz) = (y_offset_m + 0.03 * (u - 0.5), 0.02 + 0.06 * u);
        let targets: Vec<IkTarget> = (0..N_STEPS)
            .map(|t| {
                let s = t as f64 / (N_STEPS - 1) as f64;
                let bump = (std::f64::consts::PI * s).sin();
                let p = p0 + (p1 - p0) * s;
                IkTarget::pose_wxyz([p.x, p.y + dy * bump, p.z + dz * bump], q_wxyz)
                    .expect("unit quaternion")
            })
            .collect();
        let r = ik.solve_trajectory(&targets, &initial).expect("IK input");
        assert!(
            r.all_converged(),
            "IK failed at steps {:?}",
            r.failed_steps()
        );
        initial.copy_from_slice(&r.steps[0].q);
        trajectories.push(DMatrix::from_fn(N_STEPS, chain.n_dofs(), |t, k| {
            r.steps[t].q[k]
        }));
    }
    let promp = ProMp::fit(
        &trajectories,
        chain.dof_names().iter().map(|s| s.to_string()).collect(),
        &FitOptions::default(),
    )
    .expect("ProMP fit");
    let task = TaskConstraints::from_scene(&scene, N_STEPS, 0.0).expect("scene constraints");
    (promp, task)
}

/// The segment problem at offset 0 for a benchmark; `None`, with a notice, when the scene file
/// is missing (a test asserts it instead).
pub fn for_bench() -> Option<(ProMp, TaskConstraints)> {
    if !scene_path().exists() {
        eprintln!("skipping the robot segment: scenes/three_obstacles.toml not found");
        return None;
    }
    Some(segment(0.0))
}

/// The segment problem's prior (`promp`'s marginals) and the task's constraints of every step
/// at it, the input of Optimisation 1 (with [`uniform`]).
pub fn prior_and_sets(promp: &ProMp, task: &TaskConstraints) -> (Marginals, Vec<StepSet>) {
    let initial = tcpromp::optimize::promp::initial_marginals(promp).unwrap();
    let sets = task.for_steps(&initial.mu, &initial.sigma).unwrap();
    (initial, sets)
}

/// Every step's set with every constraint at confidence `alpha`.
pub fn uniform<S: ConstraintSet>(sets: &[S], alpha: f64) -> Vec<StepConstraints<'_>> {
    sets.iter()
        .map(|s| StepConstraints::uniform(s as &dyn ConstraintSet, alpha))
        .collect()
}
