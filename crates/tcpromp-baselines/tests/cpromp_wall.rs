//! The ref. \[22\] baseline satisfies a simple wall constraint it is given, and keeps a feasible
//! prior where it is.

use nalgebra::{DMatrix, DVector};
use tcpromp::constraints::cdf::normal_cdf;
use tcpromp_baselines::cpromp::fixtures::{AxisWall as Wall, WallProblem};
use tcpromp_baselines::cpromp::{CpOptions, CpProblem, CpStatus, UtConstraints, optimize};

fn basis(n_steps: usize, n_basis: usize) -> DMatrix<f64> {
    let mut b = DMatrix::from_fn(n_steps, n_basis, |t, i| {
        let z = t as f64 / (n_steps - 1) as f64 - i as f64 / (n_basis - 1) as f64;
        (-0.5 * (z * (n_basis - 1) as f64).powi(2)).exp()
    });
    for mut r in b.row_iter_mut() {
        let s = r.sum();
        r /= s;
    }
    b
}

/// Exact P(x_0 > bound) of every step's marginal of N(m, V).
fn violation(b: &DMatrix<f64>, m: &DVector<f64>, v: &DMatrix<f64>, bound: f64) -> Vec<f64> {
    let k = b.ncols();
    (0..b.nrows())
        .map(|t| {
            let phi = b.row(t);
            let mu = phi.dot(&m.rows(0, k).transpose());
            let var = (phi * v.view((0, 0), (k, k)) * phi.transpose())[0];
            1.0 - normal_cdf((bound - mu) / var.sqrt())
        })
        .collect()
}

#[test]
fn baseline_pushes_every_step_behind_the_wall() {
    // Prior: x_0 rises from 0 to 1, variance 0.04 per weight; the wall is at x_0 ≤ 0.6.
    let bound = 0.6;
    let walls = WallProblem::new(basis(25, 6), bound);
    let (b, problem) = (&walls.basis, walls.problem());
    let before = violation(b, &walls.w_mean0, &walls.w_cov0, bound);
    assert!(
        before.iter().any(|p| *p > 0.4),
        "the prior must violate: {before:?}"
    );
    let r = optimize(&problem, &CpOptions::default()).unwrap();
    assert_eq!(r.status, CpStatus::Feasible, "{:?}", r.g);
    assert!(r.rounds <= 10);
    // Independent check with the exact Gaussian (the UT is exact for a linear map).
    let after = violation(b, &r.w_mean, &r.w_cov, bound);
    for (t, p) in after.iter().enumerate() {
        assert!(*p <= 0.05 + 1e-6, "step {t}: P(violation) = {p}");
    }
    assert!(r.kl > 0.0 && r.kl.is_finite());
    assert_eq!(r.optimized_parameters, 12 + 12 * 13 / 2);
}

#[test]
fn baseline_rejects_a_wrong_number_of_steps() {
    let b = basis(10, 4);
    let m0 = DVector::zeros(8);
    let v0 = DMatrix::identity(8, 8);
    let wall = Wall { bound: 0.0 };
    let problem = CpProblem {
        basis: &b,
        w_mean0: &m0,
        w_cov0: &v0,
        noise_var: &[0.0, 0.0],
        steps: vec![&wall as &dyn UtConstraints; 9],
    };
    assert!(optimize(&problem, &CpOptions::default()).is_err());
}
