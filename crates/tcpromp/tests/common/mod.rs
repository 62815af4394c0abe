//! Test support shared by the integration tests of `tcpromp`.
//!
//! The one way a test finds the project's shared folder (`/work/shared`: the paper, the reference
//! URDFs and meshes): `../shared` beside the workspace root, or wherever the environment
//! variable `TCPROMP_SHARED` points (for a git worktree that does not sit beside `shared`).
// Every test crate compiles this module and uses a part of it.
#![allow(dead_code)]

use std::path::PathBuf;

/// The variable that overrides the location of the shared folder.
pub const SHARED_ENV: &str = "TCPROMP_SHARED";

/// The shared folder: `$TCPROMP_SHARED` when set, else `../shared` beside the workspace root.
pub fn shared_root() -> PathBuf {
    std::env::var_os(SHARED_ENV)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"))
}

/// What a test does about a file it needs from the shared folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SharedFile {
    /// The file is there: the test runs.
    Present,
    /// The shared folder is absent (a user's clone, or a CI clone without it): skip with a notice.
    Skip,
    /// CI (`CI=true`) with the shared folder present but the file missing: the test fails, so CI
    /// cannot pass by skipping what it was meant to check.
    Fail,
}

/// The rule of [`shared_path`], as a pure function of what exists.
pub fn shared_file_rule(ci: bool, root_exists: bool, file_exists: bool) -> SharedFile {
    match (file_exists, ci && root_exists) {
        (true, _) => SharedFile::Present,
        (false, true) => SharedFile::Fail,
        (false, false) => SharedFile::Skip,
    }
}

/// `CI=true` in the environment (what CI services set).
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v.eq_ignore_ascii_case("true"))
}

/// `relative` inside the shared folder when it exists; otherwise prints the skip notice every
/// caller relies on and returns `None`, so the test returns without asserting.
///
/// # Panics
/// When `CI=true`, the shared folder exists and `relative` is missing from it
/// ([`SharedFile::Fail`]).
pub fn shared_path(relative: &str) -> Option<PathBuf> {
    let root = shared_root();
    let path = root.join(relative);
    match shared_file_rule(in_ci(), root.is_dir(), path.exists()) {
        SharedFile::Present => Some(path),
        SharedFile::Fail => panic!(
            "CI=true and the shared folder {} exists, but {} is missing: the test cannot run",
            root.display(),
            path.display()
        ),
        SharedFile::Skip => {
            // Written to the stderr handle directly, not with `eprintln!`: the test harness
            // captures the macros' output of passing tests, and a skip must be visible in every
            // CI log.
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr(),
                "skipping: ../shared not found ({} is missing; set {SHARED_ENV} to the shared folder)",
                path.display()
            );
            None
        }
    }
}

/// The proptest settings of every property test: `cases` cases from one fixed seed, so a run
/// is the same on every machine and a failure reproduces (no new seed per run; no failure file).
pub fn proptest_config(cases: u32) -> proptest::test_runner::Config {
    proptest_config_seeded(cases, 20_261_216)
}

/// [`proptest_config`] from another fixed seed (the tests whose cases were drawn from their own).
/// No failure file is written: with a fixed seed, a failure reproduces from the seed alone.
pub fn proptest_config_seeded(cases: u32, seed: u64) -> proptest::test_runner::Config {
    proptest::test_runner::Config {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(seed),
        failure_persistence: None,
        ..proptest::test_runner::Config::default()
    }
}

/// `n_basis` Gaussian basis functions of width 1/(n_basis − 1) over z = t/(n_steps − 1),
/// normalised to sum 1 at every step: row t holds the step's activations (the basis of the
/// small task-space problems).
pub fn normalized_gaussian_basis(n_steps: usize, n_basis: usize) -> Vec<Vec<f64>> {
    let width = 1.0 / (n_basis - 1) as f64;
    (0..n_steps)
        .map(|t| {
            let z = t as f64 / (n_steps - 1) as f64;
            let r: Vec<f64> = (0..n_basis)
                .map(|i| (-0.5 * ((z - i as f64 * width) / width).powi(2)).exp())
                .collect();
            let s: f64 = r.iter().sum();
            r.iter().map(|v| v / s).collect()
        })
        .collect()
}

/// One joint range per dof, from `below` σ under the mean to `above` σ over it (μ_k − below·σ_k,
/// μ_k + above·σ_k): the asymmetric ranges the constraint tests put F mid-range with.
pub fn joint_ranges(
    mu: &[f64],
    sigma: &[f64],
    below: f64,
    above: f64,
) -> Vec<tcpromp::constraints::JointRange> {
    mu.iter()
        .zip(sigma)
        .enumerate()
        .map(|(dof, (m, s))| tcpromp::constraints::JointRange {
            dof,
            lower: m - below * s,
            upper: m + above * s,
        })
        .collect()
}

/// One sphere of `tool_radius` at the tool frame's origin against one sphere obstacle: the
/// smallest repeller model of the constraint tests.
pub fn tool_sphere_against(
    chain: &tcpromp::robot::Chain,
    tool_radius: f64,
    obstacle_center: nalgebra::Vector3<f64>,
    obstacle_radius: f64,
) -> tcpromp::constraints::sphere_clearance::SphereClearance {
    use tcpromp::constraints::sphere_clearance::{FrameSphere, SphereClearance};
    SphereClearance {
        parts: vec![FrameSphere {
            frame: chain.tool_frame(),
            center_local: nalgebra::Vector3::zeros(),
            radius: tool_radius,
        }],
        obstacles: vec![tcpromp::geometry::Sphere {
            center: obstacle_center,
            radius: obstacle_radius,
        }],
        frame_names: chain.frame_names().to_vec(),
    }
}
