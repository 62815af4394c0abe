//! ProMP fitting, marginals, sampling, conditioning, serialisation and input validation.

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tcpromp::constraints::prec;
use tcpromp::promp::{Basis, FitOptions, ProMp, ProMpParts};

const N_DOFS: usize = 3;
const N_STEPS: usize = 30;

fn names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("q{i}")).collect()
}

/// A known ProMP: smooth mean weights and a covariance with correlated structure across joints.
fn known_promp() -> ProMp {
    let basis = Basis::default();
    let k = basis.n_basis;
    let n_w = N_DOFS * k;
    let w_mean = DVector::from_fn(n_w, |i, _| {
        let (d, j) = (i / k, i % k);
        0.5 * (d as f64 + 1.0) * (std::f64::consts::PI * j as f64 / k as f64).sin() - 0.2 * d as f64
    });
    // Σ_w = A Aᵀ + ε I with A of rank 4: smooth modes shared by all joints.
    let a = DMatrix::from_fn(n_w, 4, |i, m| {
        let (d, j) = (i / k, i % k);
        0.05 * ((m + 1) as f64 * j as f64 / k as f64 + d as f64).cos() * (1.0 + 0.3 * d as f64)
    });
    let w_cov = &a * a.transpose() + DMatrix::identity(n_w, n_w) * 1e-6;
    let parts = ProMpParts {
        basis,
        dof_names: names(N_DOFS),
        n_steps: N_STEPS,
        w_mean,
        noise_var: vec![1e-8; N_DOFS],
        n_demos: 0,
    };
    ProMp::new(parts, w_cov).unwrap()
}

#[test]
fn fit_to_samples_of_a_known_promp_recovers_its_marginals() {
    let truth = known_promp();
    let n = 1000;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let samples = truth.sample_trajectories(n, N_STEPS, &mut rng);
    let fitted = ProMp::fit(&samples, names(N_DOFS), &FitOptions::default()).unwrap();
    let (mt, mf) = (truth.marginals(), fitted.marginals());
    let k = prec::PROMP_RECOVERY_SIGMAS;
    for t in 0..N_STEPS {
        for d in 0..N_DOFS {
            let s = mt.sigma[t][d];
            let mean_err = (mf.mu[t][d] - mt.mu[t][d]).abs();
            assert!(
                mean_err <= k * s / (n as f64).sqrt(),
                "μ at t={t}, d={d}: {mean_err}"
            );
            // Standard error of a sample standard deviation is σ/√(2N).
            let sd_err = (mf.sigma[t][d] - s).abs();
            assert!(
                sd_err <= k * s / (2.0 * n as f64).sqrt(),
                "σ at t={t}, d={d}: {sd_err} of {s}"
            );
        }
        // Cross-joint correlations are recovered too.
        let c_true = mt.cov[t][(0, 2)] / (mt.sigma[t][0] * mt.sigma[t][2]);
        let c_fit = mf.cov[t][(0, 2)] / (mf.sigma[t][0] * mf.sigma[t][2]);
        assert!((c_true - c_fit).abs() <= k * (1.0 - c_true * c_true) / (n as f64).sqrt() + 1e-3);
    }
}

#[test]
fn marginal_is_the_projection_of_the_weight_gaussian() {
    // Slow oracle: Σ_t = Ψᵀ Σ_w Ψ + Σ_n with the full block matrix.
    let p = known_promp();
    for &z in &[0.0, 0.37, 1.0] {
        let psi = p.psi(z);
        let mu = psi.tr_mul(p.w_mean());
        let mut cov = psi.tr_mul(&(p.w_cov() * &psi));
        for d in 0..N_DOFS {
            cov[(d, d)] += p.noise_var()[d];
        }
        let m = p.marginal(z);
        for i in 0..N_DOFS {
            assert!((m.mu[i] - mu[i]).abs() < 1e-12);
            assert!((m.sigma[i] - cov[(i, i)].sqrt()).abs() < 1e-12);
            for j in 0..N_DOFS {
                assert!((m.cov[(i, j)] - cov[(i, j)]).abs() < 1e-14);
            }
        }
    }
}

#[test]
fn a_single_demonstration_gives_a_valid_promp_through_it() {
    let q = DMatrix::from_fn(N_STEPS, N_DOFS, |t, d| (t as f64 * 0.1 + d as f64).sin());
    let p = ProMp::fit(
        std::slice::from_ref(&q),
        names(N_DOFS),
        &FitOptions::default(),
    )
    .unwrap();
    let m = p.marginals();
    for t in 0..N_STEPS {
        for d in 0..N_DOFS {
            assert!((m.mu[t][d] - q[(t, d)]).abs() < 1e-5, "t={t} d={d}");
            // Only the regulariser and the noise floor remain: σ ≤ √(ε + floor).
            assert!(m.sigma[t][d] > 0.0 && m.sigma[t][d] < 1.1e-3);
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    assert_eq!(p.sample_trajectories(3, N_STEPS, &mut rng).len(), 3);
}

#[test]
fn sampling_is_seeded_and_matches_the_marginals() {
    let p = known_promp();
    let a = p.sample_weights(5, &mut ChaCha8Rng::seed_from_u64(3));
    let b = p.sample_weights(5, &mut ChaCha8Rng::seed_from_u64(3));
    assert_eq!(a, b);
    let n = 4000;
    let tr = p.sample_trajectories(n, N_STEPS, &mut ChaCha8Rng::seed_from_u64(4));
    let m = p.marginals();
    let t = 12;
    for d in 0..N_DOFS {
        let mean = tr.iter().map(|x| x[(t, d)]).sum::<f64>() / n as f64;
        let s = m.sigma[t][d];
        assert!((mean - m.mu[t][d]).abs() <= prec::PROMP_RECOVERY_SIGMAS * s / (n as f64).sqrt());
    }
}

#[test]
fn conditioning_passes_through_the_point_and_reduces_variance() {
    let p = known_promp();
    let z = 0.4;
    let before = p.marginal(z);
    // A via-point the distribution supports (its joints are correlated, so an arbitrary vector
    // can be far more unlikely than its per-joint σ suggest): one sampled trajectory's value.
    let w = &p.sample_weights(1, &mut ChaCha8Rng::seed_from_u64(11))[0];
    let target: Vec<f64> = p.psi(z).tr_mul(w).iter().copied().collect();
    let q_std = vec![1e-3; N_DOFS];
    let c = p.condition(z, &target, &q_std).unwrap();
    let after = c.marginal(z);
    for d in 0..N_DOFS {
        assert!(
            after.sigma[d] < before.sigma[d],
            "σ not reduced at joint {d}"
        );
        assert!(after.sigma[d] <= 2.0 * q_std[d] + 1e-3);
        assert!(
            (after.mu[d] - target[d]).abs() <= 3.0 * q_std[d],
            "μ misses via-point at {d}: {} vs {} (before {}, σ {})",
            after.mu[d],
            target[d],
            before.mu[d],
            before.sigma[d]
        );
    }
    // Far from the via-point the distribution changes less than at it.
    let far_before = p.marginal(1.0);
    let far_after = c.marginal(1.0);
    assert!(far_after.sigma[0] <= far_before.sigma[0] + 1e-12);
    // An exact via-point (q_std = 0) is accepted and gives a valid ProMP.
    let exact = p.condition(z, &target, &[0.0; N_DOFS]).unwrap();
    let m = exact.marginal(z);
    for (mu, q) in m.mu.iter().zip(&target) {
        assert!((mu - q).abs() < 1e-6);
    }
    assert!(p.condition(z, &target[..2], &q_std).is_err());
    assert!(p.condition(z, &target, &[-1.0; N_DOFS]).is_err());
    assert!(p.condition(f64::NAN, &target, &q_std).is_err());
}

#[test]
fn json_round_trip_is_exact() {
    let truth = known_promp();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let samples = truth.sample_trajectories(20, N_STEPS, &mut rng);
    let p = ProMp::fit(&samples, names(N_DOFS), &FitOptions::default()).unwrap();
    let text = p.to_json();
    let back = ProMp::from_json(&text, "mem").unwrap();
    assert_eq!(p, back);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json");
    p.save(&path).unwrap();
    assert_eq!(ProMp::load(&path).unwrap(), p);
}

#[test]
fn bad_inputs_give_clear_errors() {
    let good = DMatrix::from_fn(N_STEPS, N_DOFS, |t, d| t as f64 * 0.01 + d as f64);
    let opts = FitOptions::default();
    // No trajectories.
    assert!(ProMp::fit(&[], names(N_DOFS), &opts).is_err());
    // NaN names trajectory, step and joint.
    let mut bad = good.clone();
    bad[(4, 2)] = f64::NAN;
    let e = ProMp::fit(&[good.clone(), bad], names(N_DOFS), &opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("trajectory 1") && e.contains("step 4") && e.contains("joint 2"),
        "{e}"
    );
    // Inconsistent lengths.
    let short = DMatrix::zeros(N_STEPS - 1, N_DOFS);
    let e = ProMp::fit(&[good.clone(), short], names(N_DOFS), &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("trajectory 1") && e.contains("resample"), "{e}");
    // Names do not match the joints.
    assert!(ProMp::fit(std::slice::from_ref(&good), names(2), &opts).is_err());
    // No regulariser with one demonstration: Σ_w is singular → a clear error, not a panic.
    let no_reg = FitOptions {
        cov_regularization: 0.0,
        ..FitOptions::default()
    };
    let e = ProMp::fit(std::slice::from_ref(&good), names(N_DOFS), &no_reg).unwrap_err();
    assert!(
        matches!(e, tcpromp::Error::NotPositiveDefinite { .. }),
        "{e}"
    );
    // Malformed files.
    let p = ProMp::fit(std::slice::from_ref(&good), names(N_DOFS), &opts).unwrap();
    let text = p.to_json();
    for (broken, needle) in [
        (
            text.replace("\"version\": 1", "\"version\": 9"),
            "version 9",
        ),
        (text.replace("tcpromp-promp", "other"), "format"),
        ("{".to_string(), "mem"),
        (
            text.replacen("\"w_mean\": [", "\"w_mean\": [1.0, ", 1),
            "expected 106",
        ),
    ] {
        let e = ProMp::from_json(&broken, "mem").unwrap_err().to_string();
        assert!(e.contains(needle), "{needle}: {e}");
    }
    // A covariance that is not positive definite.
    let k = p.n_basis() * N_DOFS;
    let parts = ProMpParts {
        dof_names: names(N_DOFS),
        n_steps: N_STEPS,
        noise_var: vec![0.0; N_DOFS],
        n_demos: 1,
        ..p.parts()
    };
    let e = ProMp::new(parts, DMatrix::zeros(k, k)).unwrap_err();
    assert!(matches!(e, tcpromp::Error::NotPositiveDefinite { .. }));
}
