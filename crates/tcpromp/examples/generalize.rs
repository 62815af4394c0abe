//! Stage 2 of the pipeline: one demonstration generalised to a new start and end, and through a
//! via-point (paper §2.1.1). Prints the start, end and via-point errors of each variant and its
//! similarity to the demonstration (Eq. 5).
//!
//! `cargo run --release -p tcpromp --example generalize` (from anywhere in the workspace).

use std::path::Path;
use tcpromp::metrics::{similarity, start_end_errors, via_point_errors};
use tcpromp::prelude::*;

/// Runs the example from the workspace root `root` and returns what it prints.
pub fn run(root: &Path) -> Result<String> {
    let raw = demo::load_csv(&root.join("data/demos/above.csv"))?;
    let demonstration = demo::prepare(&raw, demo::DEFAULT_N_STEPS)?;
    let template = Template::from_trajectory(&demonstration)?;
    let mut out = format!(
        "demonstration: {} steps over {:.2} s, from {:?} to {:?} m; feature step {}\n",
        demonstration.len(),
        demonstration.duration_s(),
        xyz(&demonstration.start()),
        xyz(&demonstration.end()),
        template.position.feature_step()
    );
    // The single-obstacle scene's start and end; a via-point 0.30 m high above the bottle.
    let scene = Scene::load(&root.join("scenes/single_obstacle.toml"))?;
    let (Some(start), Some(end)) = (scene.start, scene.end) else {
        return Err(Error::invalid("scene", "needs [start] and [end] poses"));
    };
    let plain = Task::new(start.position, end.position);
    let via = plain.clone().with_via(15, [0.40, 0.0, 0.30].into());
    for (name, task, variant) in [
        ("new start and end", &plain, Variant::Paper),
        ("via-point, paper's scalar k", &via, Variant::Paper),
        ("via-point, exact variant", &via, Variant::Exact),
    ] {
        let generated = template.generate(task, variant)?;
        let (e_start, e_end) =
            start_end_errors(&generated.positions, &start.position, &end.position)?;
        let via_errors: Vec<String> = via_point_errors(&generated.positions, &task.via_points)?
            .iter()
            .map(|e| format!("{e:.1e} m"))
            .collect();
        let s = similarity(&generated.positions, &demonstration.positions)?;
        out += &format!(
            "{name:<28} start error {e_start:.1e} m, end error {e_end:.1e} m, via-point \
             errors [{}], similarity to the demonstration {s:.4}\n",
            via_errors.join(", ")
        );
    }
    Ok(out)
}

fn xyz(p: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z].map(|v| (v * 1000.0).round() / 1000.0)
}

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    print!("{}", run(&root)?);
    Ok(())
}
