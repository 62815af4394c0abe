//! The three examples of `examples/` run as tests (`cargo test` also builds them as examples):
//! each must finish without an error, and its printed results must say what the example
//! promises — the optimised ProMP passed the sampling verification and its mean the ground-truth
//! check, every adaptation that counts as a success was checked clear.

use std::path::{Path, PathBuf};

#[allow(dead_code)]
#[path = "../examples/generalize.rs"]
mod generalize;

#[allow(dead_code)]
#[path = "../examples/optimize.rs"]
mod optimize;

#[allow(dead_code)]
#[path = "../examples/adapt.rs"]
mod adapt;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The number printed after `key` and before the next " m" in `line`.
fn metres_after(line: &str, key: &str) -> f64 {
    let rest = &line[line.find(key).unwrap_or_else(|| panic!("{key}: {line}")) + key.len()..];
    rest[..rest.find(" m").unwrap()].parse().unwrap()
}

#[test]
fn generalize_example_meets_start_end_and_the_exact_via_point() {
    let out = generalize::run(&root()).unwrap();
    let exact = out
        .lines()
        .find(|l| l.starts_with("via-point, exact variant"))
        .unwrap_or_else(|| panic!("{out}"));
    for key in ["start error ", "end error ", "via-point errors ["] {
        assert!(metres_after(exact, key) < 1e-9, "{exact}");
    }
}

#[test]
fn optimize_example_is_verified_and_checked() {
    let out = optimize::run(&root()).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.contains("sampling verification (10000 trajectories): passed"),
        "{out}"
    );
    assert!(
        out.contains("ground-truth check of the mean: CLEAR"),
        "{out}"
    );
}

#[test]
fn adapt_example_plans_and_executes_a_checked_movement() {
    let out = adapt::run(&root(), 1).unwrap();
    assert!(out.contains("execution 0: checked clear"), "{out}");
    assert!(out.contains("1 of 1 executions checked clear"), "{out}");
}
