#![allow(dead_code)] // each includer uses a part
//! The shipped task-space problems (`problems/*.json`) the benchmarks run: the benches of
//! `tcpromp` and of `tcpromp-baselines` include this file (`#[path]`).

use tcpromp::optimize::task_space::TaskSpaceProblem;

/// The shipped problems the benchmarks compare on.
pub const NAMES: [&str; 3] = ["one_obstacle", "three_obstacles", "obstacle_wall_waypoints"];

/// Every problem of [`NAMES`] that is there, parsed, with its name; a missing file is skipped
/// with a notice on stderr (a bench, not a test).
pub fn problems() -> Vec<(&'static str, TaskSpaceProblem)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../problems");
    NAMES
        .iter()
        .filter_map(|&name| {
            let path = format!("{dir}/{name}.json");
            let Ok(text) = std::fs::read_to_string(&path) else {
                eprintln!("skipping {path}: not found");
                return None;
            };
            Some((name, TaskSpaceProblem::parse(&text, &path).unwrap()))
        })
        .collect()
}
