//! Tests of the block fit: its factors, its objective and gradient, and the progress rule.

use super::*;

#[test]
fn lower_factor_reproduces_a_gram_matrix_whose_cholesky_fails_in_rounding() {
    // Rows of very different scale plus a near-duplicate row: A Aᵀ has condition ≈ 1e20,
    // beyond what a Cholesky of the product resolves; the first perturbation (of a fixed
    // family) whose Gram matrix defeats Cholesky is the case.
    let make = |k: usize| {
        DMatrix::from_fn(4, 7, |i, j| {
            let base = ((i * 7 + j * 3) % 11) as f64 - 5.0;
            let row0 = ((j * 3) % 11) as f64 - 5.0;
            match i {
                0 => row0,
                1 => row0 + 1e-9 * (((j + k) * 5 % 7) as f64 - 3.0),
                _ => base * 10f64.powi(-(3 * i as i32)),
            }
        })
    };
    let a = (0..200)
        .map(make)
        .find(|a| (a * a.transpose()).cholesky().is_none())
        .expect("some member of the family defeats Cholesky");
    let gram = &a * a.transpose();
    let l = lower_factor(&a, "test").unwrap();
    for i in 0..4 {
        assert!(l[(i, i)] > 0.0, "diagonal {i}: {}", l[(i, i)]);
        for j in i + 1..4 {
            assert_eq!(
                l[(i, j)].abs().to_bits(),
                0,
                "({i}, {j}) above the diagonal"
            );
        }
    }
    let back = &l * l.transpose();
    assert!((back - &gram).amax() < 1e-12 * gram.amax(), "{l}");
    // A zero row leaves no factor: an error, not a NaN factor.
    let mut z = a.clone();
    z.row_mut(2).fill(0.0);
    assert!(lower_factor(&z, "test").is_err());
}

#[test]
fn block_fit_gradient_matches_central_differences() {
    let basis = DMatrix::from_fn(6, 5, |t, i| {
        (-(t as f64 / 5.0 - i as f64 / 4.0).powi(2) * 8.0).exp()
    });
    let l = DMatrix::from_fn(5, 5, |i, j| {
        if j < i {
            0.02 * ((i * 3 + j) % 5) as f64 - 0.03
        } else if j == i {
            0.1 + 0.01 * i as f64
        } else {
            0.0
        }
    });
    let fit = BlockFit::new(
        &basis * l,
        1e-4,
        DVector::from_fn(6, |t, _| 0.01 + 0.002 * t as f64),
        0.3,
        // w₊ of 1 (the symmetric fit) at some steps, of 4 and 0.5 at others.
        vec![1.0, 4.0, 1.0, 4.0, 0.5, 4.0],
    );
    let x: Vec<f64> = (0..fit.dim())
        .map(|i| 0.1 * ((i * 7 % 11) as f64 - 5.0))
        .collect();
    // Targets that put the residuals at x on both sides (so both branches of w₊ are
    // checked): 1.5 and 0.6 times the fitted variance.
    let mut c = DMatrix::zeros(5, 5);
    unpack_cholesky(&x, 5, &mut c);
    let v = (&fit.b * &c).map(|e| e * e).column_sum();
    let mut fit = fit;
    fit.target = DVector::from_fn(6, |t, _| (v[t] + fit.noise) * [1.5, 0.6][t % 2]);
    let mut g = vec![0.0; x.len()];
    fit.value_and_gradient(&x, &mut g);
    let h = 1e-6;
    let mut tmp = vec![0.0; x.len()];
    for i in 0..x.len() {
        let mut xp = x.clone();
        xp[i] += h;
        let fp = fit.value_and_gradient(&xp, &mut tmp);
        xp[i] -= 2.0 * h;
        let fm = fit.value_and_gradient(&xp, &mut tmp);
        let fd = (fp - fm) / (2.0 * h);
        assert!(
            (fd - g[i]).abs() < 1e-6 * (1.0 + g[i].abs()),
            "param {i}: {} vs {fd}",
            g[i]
        );
    }
}

#[test]
fn block_fit_matches_the_dense_formula_on_a_table4_sized_block() {
    // 30 steps × 35 basis functions as on Table 4: f = ½ Σ_t w_t r_t² + β KL and
    // ∂f/∂C = Bᵀ diag(w_t r_t / s_t) B C + β (C − diag(1/C_ii)) on the lower triangle, by
    // dense products.
    let (nt, n) = (30, 35);
    let basis = DMatrix::from_fn(nt, n, |t, i| {
        (-(t as f64 / 29.0 - i as f64 / 34.0).powi(2) * 200.0).exp()
    });
    let l = DMatrix::from_fn(n, n, |i, j| match i.cmp(&j) {
        std::cmp::Ordering::Greater => 0.01 * (((i * 5 + j * 3) % 7) as f64 - 3.0),
        std::cmp::Ordering::Equal => 0.05 + 0.002 * i as f64,
        std::cmp::Ordering::Less => 0.0,
    });
    let b = &basis * &l;
    let x: Vec<f64> = (0..n_tri(n))
        .map(|i| 0.05 * ((i * 7 % 11) as f64 - 5.0))
        .collect();
    let mut c = DMatrix::zeros(n, n);
    unpack_cholesky(&x, n, &mut c);
    let v = &b * &c;
    let noise = 1e-6;
    let s = DVector::from_fn(nt, |t, _| v.row(t).norm_squared() + noise);
    // Residuals of both signs.
    let target = DVector::from_fn(nt, |t, _| s[t] * [1.4, 0.6, 1.1][t % 3]);
    let (beta, w_above) = (1e-2, 1.5);
    let fit = BlockFit::new(b.clone(), noise, target.clone(), beta, vec![w_above; nt]);
    let mut g = vec![0.0; n_tri(n)];
    let f = fit.value_and_gradient(&x, &mut g);
    let (mut f_dense, mut d) = (0.0, DVector::zeros(nt));
    for t in 0..nt {
        let r = 0.5 * (s[t] / target[t]).ln();
        let w = if r > 0.0 { w_above } else { 1.0 };
        f_dense += 0.5 * w * r * r;
        d[t] = w * r / s[t];
    }
    let kl = c.norm_squared() - n as f64 - 2.0 * c.diagonal().map(f64::ln).sum();
    f_dense += 0.5 * beta * kl;
    let mut g_c = b.transpose() * DMatrix::from_diagonal(&d) * &v + &c * beta;
    for i in 0..n {
        g_c[(i, i)] -= beta / c[(i, i)];
    }
    let mut g_dense = vec![0.0; n_tri(n)];
    pack_cholesky_gradient(&g_c, &c, &mut g_dense);
    assert!(
        (f - f_dense).abs() < 1e-12 * f_dense.abs(),
        "{f} vs {f_dense}"
    );
    let scale = g_dense.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, (a, e)) in g.iter().zip(&g_dense).enumerate() {
        assert!((a - e).abs() < 1e-12 * scale, "param {i}: {a} vs {e}");
    }
}

/// A Table 4-like block: 30 steps × 35 basis functions, a prior of rank 14 plus the 10⁻⁸ floor
/// (as 15 demonstrations give), targets changed at three steps (two shrunk, one widened).
fn table4_like_block() -> (DMatrix<f64>, Vec<f64>, f64) {
    let (nt, n, rank) = (30, 35, 14);
    let basis = DMatrix::from_fn(nt, n, |t, i| {
        (-(t as f64 / 29.0 - i as f64 / 34.0).powi(2) * 200.0).exp()
    });
    let demos = DMatrix::from_fn(n, rank, |i, d| 0.02 * ((i * 7 + d * 13) % 17) as f64 - 0.16);
    let mut cov = &demos * demos.transpose();
    for i in 0..n {
        cov[(i, i)] += 1e-8;
    }
    let l = cov.cholesky().unwrap().unpack();
    let b = &basis * &l;
    let noise = 1e-8;
    let sigma: Vec<f64> = (0..nt)
        .map(|t| {
            let s = (b.row(t).norm_squared() + noise).sqrt();
            match t {
                8 => 0.5 * s,
                9 => 0.7 * s,
                20 => 1.3 * s,
                _ => s,
            }
        })
        .collect();
    (b, sigma, noise)
}

#[test]
fn the_progress_rule_runs_the_same_iterates_and_stops_a_stalled_fit() {
    let (b, sigma, noise) = table4_like_block();
    let opts = RefitOptions::default();
    let (target, _) = raised_targets(&b, noise, &sigma, &opts);
    let above = above_weights(&b, noise, &target, &opts);
    let fit = BlockFit::new(b.clone(), noise, target, opts.kl_weight, above);
    let x0 = pack_cholesky(&DMatrix::identity(b.ncols(), b.ncols()));
    let (x_one, it_one, st_one) = minimize_block(&fit, x0.clone(), &opts);
    assert_eq!((it_one, st_one), (100, LbfgsStatus::MaxIters));
    // A ρ no window meets: windows of 10 iterations sharing their pairs are the one run, bit
    // for bit.
    let tiny = RefitOptions {
        progress_tol: 1e-300,
        ..opts.clone()
    };
    let (x_win, it_win, st_win) = minimize_block(&fit, x0.clone(), &tiny);
    assert_eq!((it_win, st_win), (it_one, st_one));
    for (a, e) in x_win.iter().zip(&x_one) {
        assert_eq!(a.to_bits(), e.to_bits());
    }
    // A coarse ρ stops at a window boundary, Converged, having done most of the decrease.
    let coarse = RefitOptions {
        progress_tol: 0.05,
        ..opts.clone()
    };
    let (x_c, it_c, st_c) = minimize_block(&fit, x0.clone(), &coarse);
    assert_eq!(st_c, LbfgsStatus::Converged);
    assert!(it_c < 100 && it_c % PROGRESS_WINDOW == 0, "{it_c}");
    let mut g = vec![0.0; x0.len()];
    let f0 = fit.value_and_gradient(&x0, &mut g);
    let f_one = fit.value_and_gradient(&x_one, &mut g);
    let f_c = fit.value_and_gradient(&x_c, &mut g);
    assert!(f_one < f_c && f_c < f0, "{f0} {f_c} {f_one}");
    assert!(f0 - f_c > 0.5 * (f0 - f_one), "{f0} {f_c} {f_one}");
}
