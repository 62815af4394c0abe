//! ref. [22]'s robot adapter (`tcpromp_baselines::cpromp_robot`) on the experiments' segment
//! problems: its maps' gradients, the fast loss against the reference path, the repeller map.

use tcpromp::robot::Kinematics;
use tcpromp_baselines::cpromp::{self, CpOptions, CpProblem, UtConstraints, UtKind};
use tcpromp_baselines::cpromp_robot::{REPELLER_OFFSET_M, RobotUt};
use tcpromp_experiments::problems::{self, BuildOptions, Problem};

/// Configuration 0 of a segment's Table 4 problem, with 6 grid heights (a small problem).
fn segment_problem(segment: &str) -> Problem {
    let opts = BuildOptions {
        segment_heights: 6,
        ..BuildOptions::default()
    };
    problems::build(problems::spec(segment, 0, 1, &opts).unwrap(), &opts).unwrap()
}

/// Central differences of every map against its analytic gradient, at the initial mean of
/// a segment problem's steps (repellers, walls, waypoints and limits all present).
#[test]
fn map_gradients_match_central_differences() {
    let p = segment_problem("segment_1");
    let m = p.promp.marginals();
    let h = 1e-6;
    for t in [0, 12, 29] {
        let ut = RobotUt::new(&p.task, t, &m.mu[t], &m.sigma[t]);
        assert!(ut.n_constraints() > 14);
        let x: Vec<f64> = m.mu[t].iter().map(|v| v + 0.01).collect();
        let mut g = vec![0.0; 7];
        let mut tmp = vec![0.0; 7];
        for j in 0..ut.n_constraints() {
            ut.value(j, &x, &mut g);
            for k in 0..7 {
                let mut xp = x.clone();
                xp[k] += h;
                let fp = ut.value(j, &xp, &mut tmp);
                xp[k] -= 2.0 * h;
                let fm = ut.value(j, &xp, &mut tmp);
                let fd = (fp - fm) / (2.0 * h);
                assert!(
                    (fd - g[k]).abs() < 1e-5 * (1.0 + g[k].abs()),
                    "step {t} {} dq{k}: {} vs {fd}",
                    ut.label(j),
                    g[k]
                );
            }
        }
    }
}

/// The fast loss of ref. \[22\] (each sigma point's kinematics once, block products) equals
/// the reference path (every map at every sigma point, dense products) on a segment problem,
/// at the start and at a point off it, with multipliers that differ per constraint.
#[test]
fn fast_loss_matches_the_reference_path_on_a_segment() {
    let p = segment_problem("segment_1");
    let m = p.promp.marginals();
    let sets: Vec<RobotUt> = (0..p.promp.n_steps())
        .map(|t| RobotUt::new(&p.task, t, &m.mu[t], &m.sigma[t]))
        .collect();
    let basis = p.promp.basis().matrix(p.promp.n_steps());
    let problem = CpProblem {
        basis: &basis,
        w_mean0: p.promp.w_mean(),
        w_cov0: p.promp.w_cov(),
        noise_var: p.promp.noise_var(),
        steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
    };
    let cp_opts = CpOptions::default();
    let lambda: Vec<Vec<f64>> = sets
        .iter()
        .enumerate()
        .map(|(t, s)| {
            (0..s.n_constraints())
                .map(|j| 20.0 * (1.0 + 0.1 * ((t + 3 * j) % 7) as f64))
                .collect()
        })
        .collect();
    let loss = cpromp::CpLoss::new(&problem, &cp_opts, &lambda).unwrap();
    let x0 = loss.initial_point().unwrap();
    let n_w = p.promp.w_mean().len();
    let mut x1 = x0.clone();
    for (i, v) in x1.iter_mut().enumerate() {
        // Means by up to 0.02 rad, log-diagonal by up to 0.1, off-diagonals unchanged.
        if i < n_w {
            *v += 0.02 * ((i % 5) as f64 - 2.0) / 2.0;
        } else if i < 2 * n_w {
            *v += 0.1 * ((i % 3) as f64 - 1.0);
        }
    }
    for x in [&x0, &x1] {
        let mut g_fast = vec![0.0; x.len()];
        let mut g_ref = vec![0.0; x.len()];
        let (f_fast, gs_fast) = loss.evaluate(x, Some(&mut g_fast));
        let (f_ref, gs_ref) = loss.evaluate_reference(x, Some(&mut g_ref));
        assert!(f_ref.is_finite());
        assert!(
            (f_fast - f_ref).abs() <= 1e-10 * (1.0 + f_ref.abs()),
            "{f_fast} vs {f_ref}"
        );
        let flat = |v: &Vec<Vec<f64>>| v.iter().flatten().copied().collect::<Vec<_>>();
        let (a, b) = (flat(&gs_fast), flat(&gs_ref));
        for (k, (u, v)) in a.iter().zip(&b).enumerate() {
            assert!((u - v).abs() <= 1e-9 * (1.0 + v.abs()), "g {k}: {u} vs {v}");
        }
        let scale = g_ref.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
        assert!(scale > 1e-3, "the gradient must not vanish");
        for (k, (u, v)) in g_fast.iter().zip(&g_ref).enumerate() {
            assert!(
                (u - v).abs() <= 1e-9 * (scale + v.abs()),
                "x_{k}: {u} vs {v}"
            );
        }
    }
}

#[test]
fn repeller_map_is_below_r_squared_exactly_when_overlapping() {
    let p = segment_problem("segment_2");
    let m = p.promp.marginals();
    let ut = RobotUt::new(&p.task, 15, &m.mu[15], &m.sigma[15]);
    let r2 = REPELLER_OFFSET_M * REPELLER_OFFSET_M;
    let mut g = vec![0.0; 7];
    let mut kin = Kinematics::new(&p.chain);
    p.chain.fk_into(&m.mu[15], &mut kin);
    let reps = p.task.repellers.as_ref().unwrap();
    let mut c = vec![0.0; reps.n_pairs()];
    reps.clearances(&kin, &mut c, None);
    let mut seen = 0;
    for j in 0..ut.n_constraints() {
        if let UtKind::Repeller { radius_sq } = ut.kind(j) {
            assert!((radius_sq - r2).abs() < 1e-15);
            let y = ut.value(j, &m.mu[15], &mut g);
            assert_eq!(y < r2, c[seen] < 0.0, "{}", ut.label(j));
            seen += 1;
        }
    }
    assert_eq!(seen, reps.n_pairs());
}
