//! Algorithm 2 on several obstacles and on scenes nobody tuned for: segment joins, mode
//! exclusion, and a task with no safe movement.

use std::path::{Path, PathBuf};
use tcpromp::adapt::{
    AdaptOptions, AdaptScene, Demonstrations, Executor, MODE_BLOCK_ATTEMPTS, ModeChoice,
    NoObserver, plan,
};
use tcpromp::demo::{DEFAULT_N_STEPS, Mode};
use tcpromp::scene::Scene;

fn path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn scene_at(p: &Path) -> AdaptScene {
    AdaptScene::from_scene(&Scene::load(p).unwrap()).unwrap()
}

fn quick() -> AdaptOptions {
    AdaptOptions {
        grid_per_axis: 3,
        ..AdaptOptions::default()
    }
}

fn demos() -> Demonstrations {
    Demonstrations::synthetic(7, DEFAULT_N_STEPS).unwrap()
}

/// Largest per-joint change between rows r and r + 1.
fn step(q: &nalgebra::DMatrix<f64>, r: usize) -> f64 {
    (0..q.ncols())
        .map(|k| (q[(r + 1, k)] - q[(r, k)]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn joined_segments_share_their_boundary_configuration_and_pass_the_dense_check() {
    let s = scene_at(&path("../../scenes/varying_above.toml"));
    let p = plan(&s, &demos(), &quick(), &NoObserver).unwrap();
    assert_eq!(p.segments.len(), 2);
    assert_eq!(p.segments[0].end_q, p.segments[1].start_q);
    let mut ex = Executor::new(&s, &p).unwrap();
    let e = ex.execute(11).unwrap();
    assert!(e.success, "{:?}", e.reason);
    // ModeChoice::Efficient (the default) promises mode consistency: the second segment's first
    // MODE_BLOCK_ATTEMPTS attempts use the first segment's mode when it is usable there, so an
    // execution accepted within them keeps one side. Uniform draws the mode per attempt.
    let active = ex.active_modes();
    let switches = |ex: &Executor<'_>| {
        let mut n = 0;
        for seed in 0..8 {
            let r = ex.execute(seed).unwrap();
            let (m0, m1) = (r.segments[0].mode, r.segments.get(1).and_then(|g| g.mode));
            if let (Some(m0), Some(m1)) = (m0, m1) {
                if ex.mode_choice == ModeChoice::Efficient
                    && active[1].contains(&m0)
                    && r.segments[1].resamples < MODE_BLOCK_ATTEMPTS
                {
                    assert_eq!(m1, m0, "seed {seed}: Efficient switched mode at once");
                }
                n += usize::from(m0 != m1);
            }
        }
        n
    };
    let efficient = switches(&ex);
    ex.mode_choice = ModeChoice::Uniform;
    let uniform = switches(&ex);
    eprintln!(
        "active modes {active:?}: mode switches over 8 seeds: efficient {efficient}, uniform {uniform}"
    );
    assert!(
        efficient <= uniform,
        "efficient {efficient} uniform {uniform}"
    );
    ex.mode_choice = ModeChoice::Efficient;
    let traj = e.trajectory.unwrap();
    let n = DEFAULT_N_STEPS;
    assert_eq!(
        traj.n_steps(),
        2 * n - 1,
        "the shared boundary row appears once"
    );
    let b = n - 1;
    for (k, v) in p.segments[0].end_q.iter().enumerate() {
        assert!((traj.q[(b, k)] - v).abs() < 1e-15);
    }
    // No jump: the steps into and out of the boundary are no larger than the largest step
    // inside either segment, which the dense check (10 sub-steps per step) interpolates.
    let inner = (0..traj.n_steps() - 1)
        .filter(|&r| r + 1 != b && r != b)
        .map(|r| step(&traj.q, r))
        .fold(0.0, f64::max);
    assert!(
        step(&traj.q, b - 1) <= inner && step(&traj.q, b) <= inner,
        "boundary steps {} {} inner {inner}; modes {:?}",
        step(&traj.q, b - 1),
        step(&traj.q, b),
        e.segments.iter().map(|s| s.mode).collect::<Vec<_>>()
    );
    let check = e.check.unwrap();
    assert!(check.clear && check.n_samples >= 10 * (traj.n_steps() - 1));
    assert!(e.min_clearance_m.unwrap() >= 0.0);
}

#[test]
fn above_is_excluded_for_a_one_metre_obstacle_with_its_reason() {
    let s = scene_at(&path("../../scenes/infinitely_high.toml"));
    let p = plan(&s, &demos(), &quick(), &NoObserver).unwrap();
    let above = p.segments[0]
        .modes
        .iter()
        .find(|m| m.mode == Mode::Above)
        .unwrap();
    let reason = above.excluded.as_deref().unwrap();
    assert!(
        reason.starts_with("above: obstacle top 1.00 m is out of reach"),
        "{reason}"
    );
    let ex = Executor::new(&s, &p).unwrap();
    assert!(!ex.active_modes()[0].contains(&Mode::Above));
    let e = ex.execute(5).unwrap();
    assert!(e.success, "{:?}", e.reason);
    assert_ne!(e.segments[0].mode, Some(Mode::Above));
}

#[test]
fn an_untuned_sphere_and_box_scene_is_executed_safely() {
    // Written for this test, nothing tuned to it (see tests/data/adapt_sphere_box.toml).
    let s = scene_at(&path("tests/data/adapt_sphere_box.toml"));
    let p = plan(&s, &demos(), &quick(), &NoObserver).unwrap();
    let ex = Executor::new(&s, &p).unwrap();
    let ok = (0..5).filter(|&k| ex.execute(k).unwrap().success).count();
    assert_eq!(ok, 5);
}

#[test]
fn a_start_inside_an_obstacle_has_no_safe_movement_with_a_reason() {
    let text = std::fs::read_to_string(path("../../scenes/single_obstacle.toml"))
        .unwrap()
        .replace(
            "position = [0.25, 0.0, 0.10]",
            "position = [0.40, 0.0, 0.10]",
        );
    let scene = Scene::from_toml_str(&text, "inside.toml", Path::new(".")).unwrap();
    let s = AdaptScene::from_scene(&scene).unwrap();
    match plan(&s, &demos(), &quick(), &NoObserver) {
        Err(tcpromp::Error::NoSolution(reason)) => {
            assert!(
                reason.contains("start") && reason.contains("inside obstacle 0"),
                "{reason}"
            );
        }
        other => panic!("expected NoSolution, got {other:?}"),
    }
}
