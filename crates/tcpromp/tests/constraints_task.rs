//! Feature-step detection over a ProMP's marginals and the Monte-Carlo check beside moment
//! matching.

mod common;

use nalgebra::{DMatrix, Vector3};
use std::sync::Arc;
use tcpromp::constraints::{
    ConstraintSet, Evaluation, MomentSet, Repellers, StepConstraints, StepWaypoint,
    TaskConstraints, Waypoint, evaluate_steps, monte_carlo,
};
use tcpromp::promp::{FitOptions, ProMp};
use tcpromp::robot::xarm7_gripper;

const MU: [f64; 7] = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
const N_MC: usize = 100_000;
/// Standard errors a Monte-Carlo estimate may differ by (one-sided normal tail 2.9e-7).
const Z_MC: f64 = 5.0;
/// Constraint indices of the repeller test's set: the waypoint, then the repeller.
const WAYPOINT: usize = 0;
const REPELLER: usize = 1;

/// Standard error of a Monte-Carlo probability estimate.
fn standard_error(p: f64, n: usize) -> f64 {
    (p * (1.0 - p) / n as f64).sqrt().max(1.0 / n as f64)
}

#[test]
fn monte_carlo_agrees_with_the_exact_joint_range_and_is_seeded() {
    // Joint ranges need no moment matching: F is exact, so Monte-Carlo must agree within 5 SE.
    let chain = Arc::new(xarm7_gripper());
    let sigma = [0.05, 0.1, 0.02, 0.07, 0.05, 0.05, 0.3];
    let ranges = common::joint_ranges(&MU, &sigma, 1.0, 1.7);
    let c = StepConstraints::new(chain, MomentSet::Corners, ranges, vec![], vec![], None).unwrap();
    let mut e = Evaluation::default();
    c.evaluate(&MU, &sigma, false, &mut e);
    let mc = monte_carlo(&c, &MU, &sigma, N_MC, 42).unwrap();
    for (f, m) in e.probabilities.iter().zip(&mc) {
        assert!(
            (f - m).abs() <= Z_MC * standard_error(*f, N_MC),
            "exact {f}, Monte-Carlo {m}"
        );
    }
    assert_eq!(mc, monte_carlo(&c, &MU, &sigma, N_MC, 42).unwrap());
    assert!(monte_carlo(&c, &MU, &sigma, 0, 1).is_err());
}

#[test]
fn moment_matching_beside_monte_carlo_for_a_repeller_and_a_waypoint() {
    let chain = Arc::new(xarm7_gripper());
    let sigma = [0.02; 7];
    let kin = chain.fk(&MU).unwrap();
    let tool = kin.tool().translation.vector;
    // A sphere obstacle 2 cm beyond the tool sphere's surface, and a waypoint 1.5 mm from the
    // mean tool position with a 5 mm tolerance.
    let model = common::tool_sphere_against(
        &chain,
        0.05,
        tool + Vector3::new(0.05 + 0.02 + 0.05, 0.0, 0.0),
        0.05,
    );
    let waypoint = Waypoint {
        frame: chain.tool_frame(),
        target: tool + Vector3::new(0.0015, 0.0, 0.0),
        tolerance_m: 0.005,
    };
    // (set, σ scale, moment-matched F per constraint, Monte-Carlo estimate per constraint)
    let scales = [0.25, 1.0, 2.0, 4.0];
    let mut rows = Vec::new();
    for set in [MomentSet::Corners, MomentSet::SigmaPoints { kappa: 1.0 }] {
        for sig_scale in scales {
            let s: Vec<f64> = sigma.iter().map(|x| x * sig_scale).collect();
            let c = StepConstraints::new(
                chain.clone(),
                set,
                vec![],
                vec![waypoint],
                vec![],
                Some(Repellers::with_witnesses(Arc::new(model.clone()), 0.0)),
            )
            .unwrap();
            let mut e = Evaluation::default();
            c.evaluate(&MU, &s, false, &mut e);
            let mc = monte_carlo(&c, &MU, &s, N_MC, 7).unwrap();
            assert_eq!(c.label(WAYPOINT), "waypoint 0 (link_tcp)");
            assert!(
                c.label(REPELLER).starts_with("repeller"),
                "{}",
                c.label(REPELLER)
            );
            for (j, (f, m)) in e.probabilities.iter().zip(&mc).enumerate() {
                println!(
                    "{set:?} σ = {:.3}: {:<40} moment-matched {f:.4}  Monte-Carlo {m:.4} (±{:.4})",
                    s[0],
                    c.label(j),
                    standard_error(*m, N_MC)
                );
            }
            rows.push((set, sig_scale, e.probabilities.clone(), mc));
        }
    }
    // Every comparison allows Z_MC standard errors of the Monte-Carlo estimate (its only noise;
    // the moment-matched F is deterministic): a one-sided normal tail of 3e-7 per comparison.
    let se = |m: f64| Z_MC * standard_error(m, N_MC);
    let row = |set: MomentSet, scale: f64| {
        rows.iter()
            .find(|r| r.0 == set && r.1.to_bits() == scale.to_bits())
            .map(|r| (&r.2, &r.3))
            .unwrap()
    };
    let sigma_points = MomentSet::SigmaPoints { kappa: 1.0 };
    for &(set, scale, ref f, ref mc) in &rows {
        // With the mean on the safe side of both constraints (inside the waypoint's tolerance,
        // 2 cm off the obstacle, far from a rim), the corner set's 4× variance makes both
        // estimates conservative: never above the Monte-Carlo truth.
        if set == MomentSet::Corners {
            for j in [WAYPOINT, REPELLER] {
                assert!(
                    f[j] <= mc[j] + se(mc[j]),
                    "corners σ×{scale}, {j}: {f:?} vs {mc:?}"
                );
            }
            // The sigma-point set matches mean and variance of c = |FK(q) − X̄|² to second order
            // (c is quadratic in the near-linear FK), the corner set overstates its variance 4×:
            // the sigma points are at least as close to the Monte-Carlo truth at every σ.
            let (f_sp, _) = row(sigma_points, scale);
            let j = WAYPOINT;
            assert!(
                (f_sp[j] - mc[j]).abs() <= (f[j] - mc[j]).abs() + se(mc[j]),
                "σ×{scale}: sigma points {} corners {} Monte-Carlo {}",
                f_sp[j],
                f[j],
                mc[j]
            );
        }
    }
    // More spread around a mean inside both safe sets moves mass out of them: every estimate,
    // moment-matched or sampled, is non-increasing in σ.
    for set in [MomentSet::Corners, sigma_points] {
        for w in scales.windows(2) {
            let ((f0, m0), (f1, m1)) = (row(set, w[0]), row(set, w[1]));
            for j in [WAYPOINT, REPELLER] {
                assert!(
                    f1[j] <= f0[j] + 1e-12,
                    "{set:?} {j}: σ×{w:?}: {} then {}",
                    f0[j],
                    f1[j]
                );
                assert!(
                    m1[j] <= m0[j] + se(m0[j]),
                    "Monte-Carlo {j}: σ×{w:?}: {} then {}",
                    m0[j],
                    m1[j]
                );
            }
        }
    }
}

#[test]
fn feature_steps_are_the_steps_near_an_obstacle() {
    // A ProMP of straight joint-space motions; a sphere next to the mean tool position of step 15.
    let chain = Arc::new(xarm7_gripper());
    let n_steps = 30;
    let demos: Vec<DMatrix<f64>> = (0..6)
        .map(|i| {
            DMatrix::from_fn(n_steps, 7, |t, d| {
                let s = t as f64 / (n_steps - 1) as f64;
                MU[d] + 0.4 * s * (1.0 + 0.1 * d as f64) + 0.01 * (i as f64 - 2.5) * (3.0 * s).sin()
            })
        })
        .collect();
    let names = chain.dof_names().iter().map(|s| s.to_string()).collect();
    let p = ProMp::fit(&demos, names, &FitOptions::default()).unwrap();
    let m = p.marginals();
    let tool15 = chain.fk(&m.mu[15]).unwrap().tool().translation.vector;
    let model =
        common::tool_sphere_against(&chain, 0.03, tool15 + Vector3::new(0.0, 0.0, 0.035), 0.01);
    let mut task = TaskConstraints::new(chain.clone());
    task.repellers = Some(Repellers::with_witnesses(Arc::new(model), 0.0));
    let tool0 = chain.fk(&m.mu[0]).unwrap().tool().translation.vector;
    task.waypoints.push(StepWaypoint {
        step: 0,
        waypoint: Waypoint {
            frame: chain.tool_frame(),
            target: tool0 + Vector3::new(0.05, 0.0, 0.0),
            tolerance_m: 0.001,
        },
    });
    let reports = evaluate_steps(&task, &m).unwrap();
    assert_eq!(reports.len(), n_steps);
    let features: Vec<usize> = reports
        .iter()
        .filter(|r| !r.violated.is_empty())
        .map(|r| r.step)
        .collect();
    assert!(
        features.contains(&15) && features.contains(&0),
        "{features:?}"
    );
    assert!(!features.contains(&29), "{features:?}");
    // Step 0 violates its waypoint (5 cm away) but keeps its learned joint ranges (F = 0.9545).
    let r0 = &reports[0];
    for &j in &r0.violated {
        assert!(!r0.labels[j].starts_with("joint_range"), "{}", r0.labels[j]);
    }
    assert!(r0.labels.iter().any(|l| l.starts_with("waypoint")));
    for r in &reports {
        for (l, f) in r.labels.iter().zip(&r.probabilities) {
            if l.starts_with("joint_range") {
                assert!((f - 0.9545).abs() < 1e-3 || *f >= 0.95, "{l}: {f}");
            }
        }
    }
    // A waypoint beyond the last step is an error, not a panic.
    task.waypoints[0].step = 40;
    assert!(evaluate_steps(&task, &m).is_err());
}

#[test]
fn monte_carlo_reports_equal_the_step_by_step_estimates_and_report_progress() {
    let chain = Arc::new(xarm7_gripper());
    let n_steps = 10;
    let demos: Vec<DMatrix<f64>> = (0..4)
        .map(|i| {
            DMatrix::from_fn(n_steps, 7, |t, d| {
                let s = t as f64 / (n_steps - 1) as f64;
                MU[d] + 0.3 * s + 0.02 * (i as f64 - 1.5) * (3.0 * s).sin()
            })
        })
        .collect();
    let names = chain.dof_names().iter().map(|s| s.to_string()).collect();
    let m = ProMp::fit(&demos, names, &FitOptions::default())
        .unwrap()
        .marginals();
    let mut task = TaskConstraints::new(chain.clone());
    let tool4 = chain.fk(&m.mu[4]).unwrap().tool().translation.vector;
    task.waypoints.push(StepWaypoint {
        step: 4,
        waypoint: Waypoint {
            frame: chain.tool_frame(),
            target: tool4,
            tolerance_m: 0.01,
        },
    });
    let mut reports = evaluate_steps(&task, &m).unwrap();
    reports.retain(|r| r.step >= 3 && r.step <= 5);
    let mut seen = Vec::new();
    let mut observer =
        |p: &tcpromp::progress::Progress<'_>| seen.push((p.stage.to_string(), p.done, p.total));
    tcpromp::constraints::monte_carlo_reports(&task, &m, &mut reports, 2_000, 9, &mut observer)
        .unwrap();
    let done: Vec<(usize, usize)> = seen.iter().map(|s| (s.1, s.2)).collect();
    assert_eq!(done, [(0, 3), (1, 3), (2, 3), (3, 3)]);
    assert!(seen[1].0.contains("step 4"), "{seen:?}");
    for r in &reports {
        let t = r.step;
        let c = task.for_step(t, &m.mu[t], &m.sigma[t]).unwrap();
        let direct = monte_carlo(&c, &m.mu[t], &m.sigma[t], 2_000, 9 + t as u64).unwrap();
        assert_eq!(r.monte_carlo.as_ref().unwrap(), &direct);
    }
    // One estimate per constraint of the step, the waypoint's among them.
    let r4 = &reports[1];
    assert_eq!(r4.monte_carlo.as_ref().unwrap().len(), r4.labels.len());
    assert!(
        r4.labels.iter().any(|l| l.starts_with("waypoint")),
        "{:?}",
        r4.labels
    );
}
