//! Stage 8 of the pipeline, Algorithm 2 (paper §3): the offline plan for the single-obstacle
//! scene from the shipped demonstrations of the three modes, then online executions, each
//! accepted only after the ground-truth check of the whole joint trajectory.
//!
//! `cargo run --release -p tcpromp --example adapt` (a few seconds; the offline stage dominates).

use std::path::Path;
use tcpromp::prelude::*;

/// Runs the example from the workspace root `root` with `executions` online executions (seeds
/// 0, 1, …) and returns what it prints.
pub fn run(root: &Path, executions: u64) -> Result<String> {
    let scene = Scene::load(&root.join("scenes/single_obstacle.toml"))?;
    let scene = AdaptScene::from_scene(&scene)?;
    let one = |mode: Mode| -> Result<Trajectory> {
        let raw = demo::load_csv(&root.join(format!("data/demos/{}.csv", mode.name())))?;
        demo::prepare(&raw, demo::DEFAULT_N_STEPS)
    };
    let demos = Demonstrations {
        above: one(Mode::Above)?,
        left: one(Mode::Left)?,
        right: one(Mode::Right)?,
    };
    let plan = plan(&scene, &demos, &AdaptOptions::default(), &NoObserver)?;
    let mut out = format!(
        "offline plan: {} segment(s) in {:.2} s\n",
        plan.segments.len(),
        plan.offline_s
    );
    for (i, segment) in plan.segments.iter().enumerate() {
        for m in &segment.modes {
            out += &match &m.excluded {
                Some(reason) => format!("  segment {i}, mode {}: excluded ({reason})\n", m.mode),
                None => format!(
                    "  segment {i}, mode {}: {} feature steps, threshold {}\n",
                    m.mode,
                    m.feature_steps.len(),
                    m.threshold
                ),
            };
        }
    }
    let executor = Executor::new(&scene, &plan)?;
    let mut successes = 0;
    for seed in 0..executions {
        let e = executor.execute(seed)?;
        // `success` is set only when the joined trajectory passed the ground-truth check.
        successes += usize::from(e.success);
        let modes: Vec<String> = e
            .segments
            .iter()
            .map(|s| s.mode.map_or("—".into(), |m| m.to_string()))
            .collect();
        out += &format!(
            "execution {seed}: {} via mode(s) {}, minimum clearance {}, online {:.1} ms\n",
            if e.success {
                "checked clear"
            } else {
                "no safe movement"
            },
            modes.join(", "),
            e.min_clearance_m
                .map_or("—".into(), |c| format!("{c:.4} m")),
            1e3 * e.online_s
        );
        if let Some(reason) = &e.reason {
            out += &format!("  reason: {reason}\n");
        }
    }
    out += &format!("{successes} of {executions} executions checked clear\n");
    Ok(out)
}

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    print!("{}", run(&root, 5)?);
    Ok(())
}
