use super::*;
use crate::constraints::cdf::normal_cdf;

/// x_t = w (one basis function equal to 1 at every step) with a one-sided limit x ≤ b
/// checked at every step: the holding share is Φ((b − μ)/σ) exactly.
struct Limit {
    d: StepDescription,
    b: f64,
}

impl SampledConstraints for Limit {
    fn n_dofs(&self) -> usize {
        1
    }
    fn describe(&self, _t: usize) -> &StepDescription {
        &self.d
    }
    fn check(&self, _t: usize, x: &[&[f64]], holds: &mut [u64], violated: &mut [u64]) {
        for (v, xb) in violated.iter_mut().zip(x[0]) {
            if *xb <= self.b {
                holds[0] += 1;
            } else {
                *v |= ConstraintKind::Wall.bit();
            }
        }
    }
}

fn limit(alpha: f64, b: f64) -> Limit {
    Limit {
        d: StepDescription {
            labels: vec!["limit".into()],
            kinds: vec![ConstraintKind::Wall],
            alpha: vec![alpha],
        },
        b,
    }
}

#[test]
fn a_limit_on_a_gaussian_matches_phi_within_its_standard_error() {
    let basis = DMatrix::from_element(3, 1, 1.0);
    let (mu, sd) = (0.2, 0.5);
    let mean = DVector::from_element(1, mu);
    let factor = DMatrix::from_element(1, 1, sd);
    let sampler = WeightSampler {
        basis: &basis,
        w_mean: &mean,
        w_factor: &factor,
        noise_var: &[0.0],
    };
    let b = 1.0;
    let exact = normal_cdf((b - mu) / sd);
    let opts = VerifyOptions {
        n_samples: 40_000,
        seed: 9,
        se_factor: 3.0,
    };
    let v = verify(&sampler, &limit(0.9, b), &opts).unwrap();
    for s in &v.steps {
        let (p, se) = (s.probability[0], s.standard_error[0]);
        assert!(
            (p - exact).abs() <= 3.0 * se,
            "{p} vs Φ = {exact} (SE {se})"
        );
    }
    // Every step sees the same sampled w, so the union equals the per-step share.
    let r = v.kind(ConstraintKind::Wall).unwrap();
    assert!((r.union_violation_rate - (1.0 - v.steps[0].probability[0])).abs() < 1e-12);
    assert!(v.passed, "{v:?}");
    // α above Φ by 10 SE fails, and every step is listed.
    let se = (exact * (1.0 - exact) / opts.n_samples as f64).sqrt();
    let v = verify(&sampler, &limit(exact + 10.0 * se, b), &opts).unwrap();
    assert!(!v.passed);
    assert_eq!(v.shortfalls.len(), 3);
    assert!(v.shortfall_summary(2).contains("1 more"));
    // The same seed gives the same counts; too few samples give no verdict.
    let again = verify(&sampler, &limit(exact + 10.0 * se, b), &opts).unwrap();
    assert_eq!(again.steps, v.steps);
    let few = VerifyOptions {
        n_samples: MIN_SAMPLES - 1,
        ..opts
    };
    assert!(verify(&sampler, &limit(0.9, b), &few).is_err());
}

#[test]
fn correlated_dofs_are_sampled_with_their_correlation() {
    // Two dofs with correlation −0.9: P(x0 + x1 ≤ 0.3) is Φ(0.3 / sd(x0 + x1)).
    struct Sum(StepDescription);
    impl SampledConstraints for Sum {
        fn n_dofs(&self) -> usize {
            2
        }
        fn describe(&self, _t: usize) -> &StepDescription {
            &self.0
        }
        fn check(&self, _t: usize, x: &[&[f64]], holds: &mut [u64], _v: &mut [u64]) {
            holds[0] += x[0]
                .iter()
                .zip(x[1])
                .filter(|(a, b)| *a + *b <= 0.3)
                .count() as u64;
        }
    }
    let basis = DMatrix::from_element(2, 1, 1.0);
    let cov = DMatrix::from_row_slice(2, 2, &[1.0, -0.9, -0.9, 1.0]);
    let factor = cov.clone().cholesky().unwrap().l();
    let mean = DVector::zeros(2);
    let c = Sum(StepDescription {
        labels: vec!["sum".into()],
        kinds: vec![ConstraintKind::Wall],
        alpha: vec![0.5],
    });
    let n = 20_000;
    let v = verify(
        &WeightSampler {
            basis: &basis,
            w_mean: &mean,
            w_factor: &factor,
            noise_var: &[0.0, 0.0],
        },
        &c,
        &VerifyOptions {
            n_samples: n,
            seed: 4,
            se_factor: 3.0,
        },
    )
    .unwrap();
    let exact = normal_cdf(0.3 / (2.0f64 - 1.8).sqrt());
    let (p, se) = (v.steps[0].probability[0], v.steps[0].standard_error[0]);
    assert!((p - exact).abs() <= 3.0 * se.max(1e-4), "{p} vs {exact}");
    // Independent dofs would give Φ(0.3/√2) ≈ 0.58, far below.
    assert!(p > 0.7);
}
