//! Stages 1–7 and 9 of the pipeline, the crate's quick start with printed results: the shipped
//! "above" demonstration generalised through a grid of via-points above the bottle of the
//! single-obstacle scene, trajectory IK, a joint-space ProMP, Algorithm 1 under the scene's
//! chance constraints with the sampling verification, and the ground-truth check of the optimised
//! ProMP's mean.
//!
//! `cargo run --release -p tcpromp --example optimize` (about 1.5 s).

use std::path::Path;
use tcpromp::prelude::*;

/// Runs the example from the workspace root `root` and returns what it prints. Errors when the
/// verification or the check fails, so that a run that prints is a run that passed.
pub fn run(root: &Path) -> Result<String> {
    let scene = Scene::load(&root.join("scenes/single_obstacle.toml"))?;
    let chain = scene.chain()?;
    let n_steps = demo::DEFAULT_N_STEPS;
    let geometry = RobotGeometry::xarm7(&chain)?;
    let check_scene = CheckScene::from_scene(&scene, &chain, &geometry)?;
    let raw = demo::load_csv(&root.join("data/demos/above.csv"))?;
    let demonstration = demo::prepare(&raw, n_steps)?;
    let template = Template::from_trajectory(&demonstration)?;

    // A 4 × 4 grid of via-points above the bottle (x = 0.40 m): y within ±2 cm, z 0.26–0.34 m.
    let mut tools = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            let y = -0.02 + 0.04 * i as f64 / 3.0;
            let z = 0.26 + 0.08 * j as f64 / 3.0;
            let task =
                Task::new(check_scene.start, check_scene.end).with_via(15, [0.40, y, z].into());
            tools.push(template.generate(&task, Variant::Exact)?);
        }
    }
    let mut ik = IkSolver::new(&chain, IkOptions::default())?;
    let down = demo::synthetic::gripper_down();
    let set = joint_set(
        &mut ik,
        &check_scene,
        &tools,
        &down,
        chain.home(),
        None,
        &[],
        &[],
    )?;
    let mut out = format!(
        "{} tool trajectories, {} joint trajectories by IK ({} IK failures), largest IK error \
         {:.1e} m\n",
        tools.len(),
        set.joint_trajectories.len(),
        set.ik_failures,
        set.ik_max_position_error_m
    );
    let fit = FitOptions {
        cov_regularization: 1e-9,
        noise_floor: 1e-9,
        ..FitOptions::default()
    };
    let names = chain.dof_names().iter().map(|s| s.to_string()).collect();
    let promp = ProMp::fit(&set.joint_trajectories, names, &fit)?;
    out += &format!(
        "ProMP: {} joints × {} basis functions, {} steps\n",
        promp.n_dofs(),
        promp.n_basis(),
        promp.n_steps()
    );

    let task = TaskConstraints::from_scene(&scene, n_steps, 0.0)?;
    let opts = Algorithm1Options::default();
    let result = optimize_promp(&promp, &task, &opts, &RefitOptions::default())?;
    let v = &result.verification;
    out += &format!(
        "Algorithm 1: feature steps {:?}, {:.1} % of the 2σ ranges kept, {:.2} s; estimate \
         (moment matching): {}\n",
        result.marginals.feature_steps,
        100.0 * result.range_kept,
        result.time_s,
        if result.marginals.estimated_all_feasible() {
            "all feasible"
        } else {
            "some step infeasible"
        }
    );
    out += &format!(
        "sampling verification ({} trajectories): {} — {} shortfalls\n",
        v.n_samples,
        if v.passed { "passed" } else { "FAILED" },
        v.shortfalls.len()
    );
    if !v.passed {
        return Err(Error::NoSolution(format!(
            "{out}shortfalls: {:?}",
            v.shortfalls
        )));
    }

    let q = result.promp.trajectory(result.promp.w_mean(), n_steps);
    let mean = JointTrajectory::new(demonstration.times_s.clone(), q)?;
    let report = check_trajectory(&check_scene, &mean, &CheckSettings::default())?;
    let clearance = report
        .obstacle_clearances
        .iter()
        .map(|p| p.min_clearance_m)
        .fold(f64::INFINITY, f64::min);
    out += &format!(
        "ground-truth check of the mean: {} (minimum clearance {clearance:.4} m, start error \
         {:.1e} m, end error {:.1e} m)\n",
        if report.clear { "CLEAR" } else { "NOT CLEAR" },
        report.start_error_m,
        report.end_error_m
    );
    if !report.clear {
        return Err(Error::NoSolution(format!("{out}{:?}", report.violations)));
    }
    Ok(out)
}

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    print!("{}", run(&root)?);
    Ok(())
}
