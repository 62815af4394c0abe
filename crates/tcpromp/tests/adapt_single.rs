//! Algorithm 2 end to end on the shipped single-obstacle scene (paper §4.1): offline plan,
//! online executions, the ground-truth check, the plan's JSON round trip and reproducibility.

use std::path::Path;
use tcpromp::adapt::{AdaptOptions, AdaptScene, Demonstrations, Executor, NoObserver, Plan, plan};
use tcpromp::demo::DEFAULT_N_STEPS;
use tcpromp::scene::Scene;

fn scene(name: &str) -> AdaptScene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(name);
    AdaptScene::from_scene(&Scene::load(&path).unwrap()).unwrap()
}

fn quick() -> AdaptOptions {
    AdaptOptions {
        grid_per_axis: 3,
        ..AdaptOptions::default()
    }
}

#[test]
fn single_obstacle_end_to_end_is_clear_and_reproducible() {
    let s = scene("single_obstacle.toml");
    let demos = Demonstrations::synthetic(7, DEFAULT_N_STEPS).unwrap();
    let p = plan(&s, &demos, &quick(), &NoObserver).unwrap();
    assert_eq!(p.segments.len(), 1);
    for m in &p.segments[0].modes {
        eprintln!(
            "{:?}: excluded {:?} feature {} threshold {} separable {} kept {}",
            m.mode,
            m.excluded,
            m.feature_steps.len(),
            m.threshold,
            m.separable,
            m.training.kept
        );
    }
    let ex = Executor::new(&s, &p).unwrap();
    let mut successes = 0;
    for seed in 0..10 {
        let e = ex.execute(seed).unwrap();
        if e.success {
            successes += 1;
            // Success is the dense ground-truth check of the joined trajectory.
            let check = e.check.as_ref().unwrap();
            assert!(check.clear && e.min_clearance_m.unwrap() >= 0.0);
            assert!(check.n_samples >= 10 * (DEFAULT_N_STEPS - 1));
        } else {
            eprintln!("seed {seed}: {:?}", e.reason);
        }
    }
    assert_eq!(successes, 10);
    // Same seed, same trajectory.
    let a = ex.execute(3).unwrap().trajectory.unwrap();
    let b = ex.execute(3).unwrap().trajectory.unwrap();
    assert_eq!(a.q, b.q);
    // Written and read back: the same executions.
    let text = p.to_json().unwrap();
    let back = Plan::from_json_str(&text, "round trip").unwrap();
    assert_eq!(back, p);
    let ex2 = Executor::new(&s, &back).unwrap();
    let c = ex2.execute(3).unwrap().trajectory.unwrap();
    assert_eq!(a.q, c.q);
}

#[test]
fn the_modes_sampling_verification_is_opt_in_and_changes_nothing_but_its_record() {
    let s = scene("single_obstacle.toml");
    let demos = Demonstrations::synthetic(7, DEFAULT_N_STEPS).unwrap();
    let fast = plan(&s, &demos, &quick(), &NoObserver).unwrap();
    let verified_opts = AdaptOptions {
        verify_modes: true,
        ..quick()
    };
    let verified = plan(&s, &demos, &verified_opts, &NoObserver).unwrap();
    let mut n_modes = 0;
    for (a, b) in fast.segments[0]
        .modes
        .iter()
        .zip(&verified.segments[0].modes)
    {
        assert_eq!(a.excluded, b.excluded);
        if a.excluded.is_some() || a.optimization.refit_error.is_some() {
            continue;
        }
        n_modes += 1;
        // Not run by default: no verdict is recorded, not even a negative one.
        assert_eq!(a.optimization.sampling_verified, None);
        assert_eq!(a.optimization.sampled_obstacle_violation_rate, None);
        // Run on request: a verdict and a rate in [0, 1], and the same bands, start values,
        // sweep and threshold (the verification only reads the optimised ProMP).
        assert!(b.optimization.sampling_verified.is_some());
        let rate = b.optimization.sampled_obstacle_violation_rate.unwrap();
        assert!((0.0..=1.0).contains(&rate));
        assert_eq!(a.bounds, b.bounds);
        assert_eq!(a.initial_q, b.initial_q);
        assert_eq!(a.sweep, b.sweep);
        assert_eq!(a.threshold, b.threshold);
    }
    assert!(n_modes >= 2, "only {n_modes} modes were optimised");
}
