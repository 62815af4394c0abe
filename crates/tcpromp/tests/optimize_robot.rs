//! Algorithm 1 with the robot chance constraints on a segment problem (three-obstacle scene,
//! ProMP learned by IK from tool paths beside the obstacles): feature steps are found, optimised
//! repeller steps meet their moment-matched constraints, and a Monte-Carlo check of every
//! constraint at the optimised marginals agrees. Only two steps are optimised to keep the test
//! to seconds; `benches/optimize.rs` runs the whole segment.

#[path = "optimize_support/segment.rs"]
mod segment;

use tcpromp::constraints::{ConstraintSet, monte_carlo};
use tcpromp::optimize::{StepOptions, StepStatus, feature_steps, optimize_step};

/// Sampled probability may fall below α by this much: corner-set moment matching is an
/// approximation, and the Monte-Carlo standard error at 2·10⁴ samples is ≈ 0.0015.
const MONTE_CARLO_SLACK: f64 = 0.01;

#[test]
fn repeller_steps_of_a_segment_are_optimised_and_pass_a_monte_carlo_check() {
    // Shipped with the repository: a missing file is a failure, not a skip.
    assert!(
        segment::scene_path().exists(),
        "scenes/three_obstacles.toml is missing"
    );
    let (promp, task) = segment::segment(-0.03);
    let (initial, sets) = segment::prior_and_sets(&promp, &task);
    let step_constraints = segment::uniform(&sets, task.alpha);
    let features = feature_steps(&initial, &step_constraints).unwrap();
    eprintln!("feature steps {features:?}");
    // The 1 mm end waypoint (the redundant arm reaches it with different elbow angles, which
    // the corner set over independent joints cannot certify) and the links passing obstacle 2.
    // The start waypoint is certified since the ProMP's covariance floor is 1e-8 rad².
    assert!(features.contains(&29), "{features:?}");
    let repeller_steps: Vec<usize> = features
        .iter()
        .copied()
        .filter(|t| (1..29).contains(t))
        .collect();
    assert!(!repeller_steps.is_empty(), "{features:?}");
    let opts = StepOptions {
        max_outer: 40,
        ..StepOptions::default()
    };
    for &t in repeller_steps.iter().take(2) {
        let r = optimize_step(
            t,
            &sets[t],
            &initial.mu_at(t),
            &initial.sigma_at(t),
            &[task.alpha; 64][..sets[t].n_constraints()],
            &opts,
        );
        assert!(
            matches!(r.status, StepStatus::Converged | StepStatus::MaxIters),
            "step {t}: {:?}",
            r.status
        );
        for (j, p) in r.probabilities.iter().enumerate() {
            assert!(
                *p >= task.alpha - opts.feasibility_tol,
                "step {t} {}: {p}",
                r.labels[j]
            );
        }
        let mc = monte_carlo(&sets[t], &r.mu, &r.sigma, 20_000, 3).unwrap();
        for (j, p) in mc.iter().enumerate() {
            assert!(
                *p >= task.alpha - MONTE_CARLO_SLACK,
                "step {t} {}: Monte Carlo {p}",
                r.labels[j]
            );
        }
        assert!(r.kl > 0.0 && r.kl.is_finite());
    }
}
