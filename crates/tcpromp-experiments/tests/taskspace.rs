//! Generated 2-D instances of ref. [22]'s obstacle environment at quick size: Algorithm 1 meets
//! issue 10 item 2's union-violation and KL targets against ref. [22] (default setting) on the
//! first three instances of seed 1 (the `--quick` set), measured by Monte-Carlo sampling. The
//! time target is measured by `tcpromp experiment taskspace`, not asserted here (no timed
//! assertions in tests).

use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::task_space::TaskSpaceProblem;
use tcpromp_experiments::taskspace::{N_BASIS, N_STEPS, Targets, compare, generate};

#[test]
fn the_generator_is_seeded_and_builds_the_environment() {
    let a = generate(1, 0);
    let b = generate(1, 0);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    assert_ne!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&generate(1, 1)).unwrap()
    );
    for i in 0..10 {
        let f = generate(3, i);
        assert_eq!(f.basis.len(), N_STEPS);
        assert_eq!(f.basis[0].len(), N_BASIS);
        assert!(
            (1..=3).contains(&f.repellers.len()),
            "{}",
            f.repellers.len()
        );
        assert!(f.repellers.iter().all(|r| (0.3..0.6).contains(&r.radius)));
        assert!((f.violation_probability_max - 1e-3).abs() < 1e-15);
        // A valid problem: the conditioned covariance is positive definite.
        let p = TaskSpaceProblem::new(f).unwrap();
        // Each obstacle lies near the prior's mean path: within r + 0.5 of some step's mean.
        let m = p.marginals_of(&p.w_mean, &p.w_cov).unwrap();
        for r in &p.file.repellers {
            let near = (0..N_STEPS).any(|t| {
                let d = (m.mu[(t, 0)] - r.center[0]).hypot(m.mu[(t, 1)] - r.center[1]);
                d <= r.radius + 0.5 + 1e-9
            });
            assert!(
                near,
                "instance {i}: obstacle {:?} far from the path",
                r.center
            );
        }
    }
}

#[test]
fn ours_meets_the_union_and_kl_targets_on_the_quick_instances() {
    for i in 0..3 {
        let file = generate(1, i);
        let name = file.name.clone().unwrap();
        let p = TaskSpaceProblem::new(file).unwrap();
        let rows = compare(&p, &name, 20_000, 1, 1).unwrap();
        let t = Targets::of(&rows[0], &rows[1]);
        eprintln!("{name}: {rows:?}");
        assert!(rows[0].claims_feasible, "{name}: ours claims no solution");
        assert!(
            rows[0].verified,
            "{name}: ours fails the sampling verification"
        );
        assert!(
            t.union,
            "{name}: union {} vs ref. [22] {}",
            rows[0].union_violation, rows[1].union_violation
        );
        assert!(
            t.kl,
            "{name}: KL {} vs ref. [22] {}",
            rows[0].kl, rows[1].kl
        );
        // The per-step bound, by sampling: each obstacle's 1e-3, with 3 standard errors.
        let n_obstacles = p.file.repellers.len() as f64;
        let bound = 1e-3 * n_obstacles;
        let se = (bound / 20_000.0).sqrt();
        assert!(
            rows[0].step_violation_max <= bound + 3.0 * se,
            "{name}: {}",
            rows[0].step_violation_max
        );
    }
}

#[test]
fn obstacles_that_squeeze_the_path_get_their_sides_from_the_first_pass() {
    // Instance 25 of seed 1: the prior's mean passes below obstacle 0 and above obstacle 1,
    // whose gap is 0.31 wide against a prior σ of 0.3-0.4 there. Threading it (the mean path's
    // sides) costs a weight-space KL of 16; reversing obstacle 0's side, 7.7 (ref. [22]: 6.7).
    let p = TaskSpaceProblem::new(generate(1, 25)).unwrap();
    let opts = Algorithm1Options::default();
    let chosen = p.solve_ours(&opts).unwrap();
    let c = &chosen.sides;
    eprintln!("{c:?}");
    assert!(
        !c.candidates.is_empty(),
        "the two obstacles squeeze the path"
    );
    assert_eq!(c.costs.len(), c.candidates.len() + 1);
    // The choice is the cheapest scored combination.
    let best = c
        .costs
        .iter()
        .map(|k| k.refit_kl)
        .fold(f64::INFINITY, f64::min);
    let picked = match c.flipped.as_slice() {
        [] => 0,
        [i] => 1 + c.candidates.iter().position(|j| j == i).unwrap(),
        other => panic!("at most one side reversed: {other:?}"),
    };
    assert!((c.costs[picked].refit_kl - best).abs() <= 0.0, "{c:?}");
    assert_eq!(c.flipped, vec![0], "{c:?}");
    let mut fixed = p.clone();
    fixed.choose_sides = false;
    let threaded = fixed.solve_ours(&opts).unwrap();
    assert!(threaded.sides.flipped.is_empty());
    let kl = |s: &tcpromp::optimize::task_space::OursSolution| {
        tcpromp::optimize::kl::kl_gaussian(&s.refit.w_mean, &s.refit.w_cov, &p.w_mean, &p.w_cov)
            .unwrap()
    };
    let (k_chosen, k_threaded) = (kl(&chosen), kl(&threaded));
    eprintln!("KL chosen {k_chosen} threaded {k_threaded}");
    assert!(k_chosen < 0.75 * k_threaded, "{k_chosen} vs {k_threaded}");
}

#[test]
fn a_via_point_inside_an_obstacle_ends_in_a_bounded_honest_failure() {
    // An instance of the first generator (no via-point clearance): at the via-point step the
    // prior's range box μ⁰ ± 2σ⁰ lies inside an obstacle, so no distribution meets the range
    // and the per-step bound there. The passes used to run away (KL 10⁶); the stall guard ends
    // them with the best refit, and the sampling verification fails it.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../problems/infeasible/via_point_inside_obstacle.json"
    ))
    .unwrap();
    let p = TaskSpaceProblem::new(serde_json::from_str(&text).unwrap()).unwrap();
    let r = p
        .run_ours(&Algorithm1Options::default(), 20_000, 1)
        .unwrap();
    eprintln!(
        "kl {} stop {} verified {}",
        r.kl, r.details["passes_stop"], r.verification.passed
    );
    assert!(!r.verification.passed);
    assert!(!r.estimated_all_feasible);
    assert!(r.kl.is_finite() && r.kl < 100.0, "KL {}", r.kl);
}
