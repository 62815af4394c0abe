//! Unit tests of ref. \[22\]'s loss: gradients against central differences, the fast path
//! against `reference.rs`, and the optimiser on small problems.

use super::loss::Loss;
use super::unscented::{MarginalRoot, UtWeights};
use super::*;
use fixtures::AxisWall;
use tcpromp::optimize::lbfgs::Objective;
use tcpromp::optimize::refit::pack_cholesky;

/// x_0 ≤ 0.6, α_c = 5 % (a wall in 2-D).
const WALL_X0: AxisWall = AxisWall { bound: 0.6 };

/// Constraints of the gradient check: a repeller, a wall and a waypoint in 2-D.
struct Mixed;

impl UtConstraints for Mixed {
    fn dim(&self) -> usize {
        2
    }
    fn n_constraints(&self) -> usize {
        3
    }
    fn kind(&self, j: usize) -> UtKind {
        [
            UtKind::Repeller { radius_sq: 0.09 },
            UtKind::Wall,
            UtKind::Waypoint { tolerance_sq: 0.25 },
        ][j]
    }
    fn alpha_c(&self, j: usize) -> f64 {
        [1e-3, 0.05, 0.05][j]
    }
    fn label(&self, j: usize) -> String {
        format!("c{j}")
    }
    fn value(&self, j: usize, x: &[f64], g: &mut [f64]) -> f64 {
        match j {
            1 => {
                g.copy_from_slice(&[0.6, 0.8]);
                0.6 * x[0] + 0.8 * x[1] - 0.2
            }
            _ => {
                let p = if j == 0 { [0.3, 0.1] } else { [0.0, 0.4] };
                g[0] = 2.0 * (x[0] - p[0]);
                g[1] = 2.0 * (x[1] - p[1]);
                (x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2)
            }
        }
    }
}

#[test]
fn loss_gradient_matches_central_differences() {
    let basis = DMatrix::from_fn(5, 3, |t, i| {
        let z = t as f64 / 4.0 - i as f64 / 2.0;
        (-4.0 * z * z).exp()
    });
    let m0 = DVector::from_fn(6, |i, _| 0.1 * i as f64 - 0.2);
    let v0 = DMatrix::from_fn(6, 6, |i, j| {
        if i == j {
            0.3
        } else {
            0.05 / (1.0 + (i + j) as f64)
        }
    });
    let steps: Vec<&dyn UtConstraints> = vec![&Mixed; 5];
    let problem = CpProblem {
        basis: &basis,
        w_mean0: &m0,
        w_cov0: &v0,
        noise_var: &[1e-3, 2e-3],
        steps,
    };
    // The textbook UT over Cholesky factors, and the official code's over symmetric roots.
    for opts in [CpOptions::default(), CpOptions::official_code()] {
        let lambda: Vec<Vec<f64>> = (0..5).map(|t| vec![20.0 + t as f64, 3.0, 7.0]).collect();
        let chol0 = v0.clone().cholesky().unwrap();
        let loss = Loss::new(
            &problem,
            &opts,
            &lambda,
            chol0.inverse(),
            2.0 * chol0.l().diagonal().iter().map(|v| v.ln()).sum::<f64>(),
        );
        let mut l = chol0.l() * 0.8;
        l[(3, 1)] += 0.1;
        let x: Vec<f64> = m0
            .iter()
            .map(|v| v + 0.05)
            .chain(pack_cholesky(&l))
            .collect();
        let mut g = vec![0.0; x.len()];
        loss.value_and_gradient(&x, &mut g);
        let mut tmp = vec![0.0; x.len()];
        let h = 1e-6;
        for i in 0..x.len() {
            let mut xp = x.clone();
            xp[i] += h;
            let fp = loss.value_and_gradient(&xp, &mut tmp);
            xp[i] -= 2.0 * h;
            let fm = loss.value_and_gradient(&xp, &mut tmp);
            let fd = (fp - fm) / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + g[i].abs()),
                "{:?} x_{i}: {} vs {fd}",
                opts.ut_scheme,
                g[i]
            );
        }
    }
}

/// Largest |a − b| / (1 + |b|) over two vectors.
fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / (1.0 + y.abs()))
        .fold(0.0, f64::max)
}

/// The fast evaluation reproduces the reference path (loss, g values, gradient) on three dofs
/// with every constraint kind, at a point away from the prior, and without gradient.
#[test]
fn fast_loss_matches_the_reference_path() {
    /// Mixed in 3-D with the third coordinate in the wall and the repeller.
    struct Mixed3;
    impl UtConstraints for Mixed3 {
        fn dim(&self) -> usize {
            3
        }
        fn n_constraints(&self) -> usize {
            4
        }
        fn kind(&self, j: usize) -> UtKind {
            [
                UtKind::Wall,
                UtKind::Repeller { radius_sq: 0.04 },
                UtKind::Waypoint { tolerance_sq: 0.3 },
                UtKind::Wall,
            ][j]
        }
        fn alpha_c(&self, j: usize) -> f64 {
            [0.05, 1e-3, 0.05, 0.025][j]
        }
        fn label(&self, j: usize) -> String {
            format!("c{j}")
        }
        fn value(&self, j: usize, x: &[f64], g: &mut [f64]) -> f64 {
            match j {
                0 => {
                    g.copy_from_slice(&[0.6, 0.0, 0.8]);
                    0.6 * x[0] + 0.8 * x[2] - 0.1
                }
                3 => {
                    g.copy_from_slice(&[0.0, -1.0, 0.0]);
                    -x[1] - 0.5
                }
                _ => {
                    let p = if j == 1 {
                        [0.2, 0.1, 0.0]
                    } else {
                        [0.0, 0.4, 0.1]
                    };
                    let mut v = 0.0;
                    for k in 0..3 {
                        g[k] = 2.0 * (x[k] - p[k]);
                        v += (x[k] - p[k]).powi(2);
                    }
                    v
                }
            }
        }
    }
    let (n_steps, k_b) = (9, 4);
    let basis = DMatrix::from_fn(n_steps, k_b, |t, i| {
        let z = t as f64 / (n_steps - 1) as f64 - i as f64 / (k_b - 1) as f64;
        (-6.0 * z * z).exp()
    });
    let n_w = 3 * k_b;
    let m0 = DVector::from_fn(n_w, |i, _| 0.07 * i as f64 - 0.3);
    let v0 = DMatrix::from_fn(n_w, n_w, |i, j| {
        if i == j {
            0.2 + 0.01 * i as f64
        } else {
            0.03 / (1.0 + (i as f64 - j as f64).abs())
        }
    });
    let problem = CpProblem {
        basis: &basis,
        w_mean0: &m0,
        w_cov0: &v0,
        noise_var: &[1e-3, 2e-3, 5e-4],
        steps: vec![&Mixed3; n_steps],
    };
    let opts = CpOptions::default();
    let lambda: Vec<Vec<f64>> = (0..n_steps)
        .map(|t| vec![20.0, 5.0 + t as f64, 7.0, 0.5])
        .collect();
    let loss = CpLoss::new(&problem, &opts, &lambda).unwrap();
    let mut x = loss.initial_point().unwrap();
    for (i, v) in x.iter_mut().enumerate() {
        *v += 0.03 * ((i * 7 % 11) as f64 - 5.0) / 5.0;
    }
    let mut g_fast = vec![0.0; x.len()];
    let mut g_ref = vec![0.0; x.len()];
    let (f_fast, gs_fast) = loss.evaluate(&x, Some(&mut g_fast));
    let (f_ref, gs_ref) = loss.evaluate_reference(&x, Some(&mut g_ref));
    assert!(f_ref.is_finite());
    assert!(
        (f_fast - f_ref).abs() <= 1e-12 * (1.0 + f_ref.abs()),
        "{f_fast} vs {f_ref}"
    );
    assert!(
        g_ref.iter().any(|v| v.abs() > 1e-3),
        "the gradient must not vanish"
    );
    let gs = |v: &Vec<Vec<f64>>| v.iter().flatten().copied().collect::<Vec<_>>();
    assert!(max_rel(&gs(&gs_fast), &gs(&gs_ref)) < 1e-12);
    assert!(
        max_rel(&g_fast, &g_ref) < 1e-10,
        "{}",
        max_rel(&g_fast, &g_ref)
    );
    let (f_only, gs_only) = loss.evaluate(&x, None);
    assert!((f_only - f_ref).abs() <= 1e-12 * (1.0 + f_ref.abs()));
    assert!(max_rel(&gs(&gs_only), &gs(&gs_ref)) < 1e-12);
}

#[test]
fn ut_weights_sum_to_one_and_reproduce_a_linear_map() {
    for scheme in [UtScheme::Textbook, UtScheme::OfficialCode] {
        for (n, kappa) in [(2, -1.0), (2, 0.0), (7, -1.0)] {
            let w = UtWeights::new(n, 0.1, 2.0, kappa, scheme);
            let total = w.wm0 + 2.0 * n as f64 * w.wi;
            assert!((total - 1.0).abs() < 1e-9, "{scheme:?} n {n}: {total}");
            // Variance of a linear map y = x_0 with S = I: Σ W_c (±spread)² = 2 W_i spread² = 1.
            assert!((2.0 * w.wi * w.spread * w.spread - 1.0).abs() < 1e-9);
        }
    }
    // The official code's λ_ut = (α² + κ)·n: n = 2, κ = 0 spreads the points √2.02 σ out, with
    // the centre's mean weight 0.02 / 2.02; the textbook λ_ut = α²(n + κ) − n spreads √0.02 σ.
    let off = UtWeights::new(2, 0.1, 2.0, 0.0, UtScheme::OfficialCode);
    assert!((off.spread - 2.02f64.sqrt()).abs() < 1e-12);
    assert!((off.wm0 - 0.02 / 2.02).abs() < 1e-12);
    let text = UtWeights::new(2, 0.1, 2.0, 0.0, UtScheme::Textbook);
    assert!((text.spread - 0.02f64.sqrt()).abs() < 1e-12);
    assert!((text.wm0 + 99.0).abs() < 1e-9);
}

/// The symmetric root is symmetric and squares to Σ; its backward rule matches central
/// differences of a scalar function of the root.
#[test]
fn symmetric_root_and_its_backward_rule() {
    let sigma = DMatrix::from_row_slice(3, 3, &[0.5, 0.1, -0.05, 0.1, 0.3, 0.02, -0.05, 0.02, 0.2]);
    let root = MarginalRoot::new(&sigma, UtScheme::OfficialCode).unwrap();
    assert!((&root.s - root.s.transpose()).amax() < 1e-14);
    assert!((&root.s * &root.s - &sigma).amax() < 1e-13);
    // f(S) = Σ_ij W_ij S_ij, so S̄ = W; ∂f/∂Σ_kl (symmetric perturbation of k,l) by differences.
    let w = DMatrix::from_fn(3, 3, |i, j| 0.3 + i as f64 - 0.7 * j as f64);
    let f = |s: &DMatrix<f64>| {
        MarginalRoot::new(s, UtScheme::OfficialCode)
            .unwrap()
            .s
            .component_mul(&w)
            .sum()
    };
    let bar = root.backward(&w);
    let sym = (&bar + bar.transpose()) * 0.5;
    let h = 1e-6;
    for k in 0..3 {
        for l in 0..=k {
            let mut e = DMatrix::zeros(3, 3);
            e[(k, l)] = h;
            e[(l, k)] = h;
            let fd = (f(&(&sigma + &e)) - f(&(&sigma - &e))) / (2.0 * h);
            let an = if k == l {
                sym[(k, k)]
            } else {
                2.0 * sym[(k, l)]
            };
            assert!(
                (fd - an).abs() < 1e-6 * (1.0 + an.abs()),
                "({k},{l}): {an} vs {fd}"
            );
        }
    }
    let not_pd = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert!(MarginalRoot::new(&not_pd, UtScheme::OfficialCode).is_none());
}

/// The official stop rule: with a wall (α_c = 0.05) every feasible step's multiplier update
/// raises the loss by ≈ λ g² ≈ 0.05, so the official code runs all 11 rounds where the default
/// rule stops at the first feasible one; the result stays feasible.
#[test]
fn official_stop_rule_runs_every_round_with_a_wall() {
    let (n_steps, k_b) = (10, 4);
    let basis = DMatrix::from_fn(n_steps, k_b, |t, i| {
        let z = t as f64 / (n_steps - 1) as f64 - i as f64 / (k_b - 1) as f64;
        (-4.5 * z * z).exp()
    });
    let walls = fixtures::WallProblem::new(basis, WALL_X0.bound);
    let problem = walls.problem();
    let default = optimize(&problem, &CpOptions::default()).unwrap();
    let official = optimize(&problem, &CpOptions::official_code()).unwrap();
    assert_eq!(default.status, CpStatus::Feasible, "{:?}", default.g);
    assert!(default.rounds < 11, "{}", default.rounds);
    assert_eq!(official.rounds, 11);
    assert_eq!(official.status, CpStatus::Feasible, "{:?}", official.g);
    // Lower multipliers on feasible steps: the official result pays less KL.
    assert!(
        official.kl < default.kl,
        "{} vs {}",
        official.kl,
        default.kl
    );
}
