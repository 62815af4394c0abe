//! Tests of the robot path's helpers (range kept, the verified path's rules).

use super::*;
use nalgebra::DMatrix;

#[test]
fn range_kept_is_one_for_the_prior_and_half_for_a_halved_sigma() {
    let m = Marginals::new(DMatrix::zeros(3, 2), DMatrix::from_element(3, 2, 0.2)).unwrap();
    assert!((range_kept(&m, &m).unwrap() - 1.0).abs() < 1e-12);
    let half = Marginals::new(DMatrix::zeros(3, 2), DMatrix::from_element(3, 2, 0.1)).unwrap();
    assert!((range_kept(&m, &half).unwrap() - 0.5).abs() < 1e-12);
    let shifted = Marginals::new(
        DMatrix::from_element(3, 2, 0.4),
        DMatrix::from_element(3, 2, 0.2),
    )
    .unwrap();
    assert!((range_kept(&m, &shifted).unwrap() - 0.5).abs() < 1e-12);
}

#[test]
fn the_target_margin_is_one_standard_error_of_the_verification() {
    let rules = VerifiedTargets::default();
    // α = 0.95, 10⁴ samples: SE = √(0.95 · 0.05 / 10⁴) = 2.179·10⁻³.
    let m = rules.margin(0.95, 10_000);
    assert!((m - 2.179_449e-3).abs() < 1e-8, "{m}");
    // Four times the samples, half the margin; off at 0 SE or without samples.
    assert!((rules.margin(0.95, 40_000) - m / 2.0).abs() < 1e-12);
    assert!(VerifiedTargets::off().margin(0.95, 10_000).abs() < 1e-300);
    assert!(rules.margin(0.95, 0).abs() < 1e-300);
}

/// A verification of one step with three constraints at the given p̂ (10⁴ samples, α = 0.95).
fn tuning(p: [f64; 3]) -> Verification {
    let se: Vec<f64> = p.iter().map(|p| (p * (1.0 - p) / 1e4).sqrt()).collect();
    Verification {
        passed: false,
        n_samples: 10_000,
        seed: 1 ^ TUNING_SEED_XOR,
        se_factor: 3.0,
        shortfalls: Vec::new(),
        tightest: None,
        obstacle_union_violation_rate: 0.0,
        kinds: Vec::new(),
        steps: vec![crate::optimize::verify::StepCheck {
            step: 4,
            labels: vec!["a".into(), "b".into(), "c".into()],
            alpha: vec![0.95; 3],
            probability: p.to_vec(),
            standard_error: se,
        }],
        time_s: 0.0,
    }
}

#[test]
fn a_tuning_sample_names_the_constraints_below_alpha_and_raises_them_by_their_shortfall() {
    // 0.951 holds, 0.9465 is 1.6 SE below α (named), 0.93 is 7.7 SE below (named, and a
    // shortfall of the verification's own test).
    let v = tuning([0.951, 0.9465, 0.93]);
    let named = named_constraints(&v, 1.0);
    assert_eq!(
        named.iter().map(|n| (n.0, n.1)).collect::<Vec<_>>(),
        vec![(4, 1), (4, 2)]
    );
    assert_eq!(sampling_score(&v, 1.0), (1, 2));
    // Better: nothing below 3 SE; worse than that: another shortfall.
    assert!(sampling_score(&tuning([0.951, 0.951, 0.946]), 1.0) < sampling_score(&v, 1.0));
    assert!(sampling_score(&tuning([0.93, 0.951, 0.93]), 1.0) > sampling_score(&v, 1.0));
    let m = 2e-3;
    let mut targets = vec![vec![0.95 + m; 3]; 5];
    raise_targets(&mut targets, &named, 0.95, m);
    assert!((targets[4][0] - 0.952).abs() < 1e-12);
    // α + m + (α + m − p̂): the target moves up by the sampled shortfall.
    assert!((targets[4][1] - (0.952 + 0.952 - 0.9465)).abs() < 1e-12);
    assert!((targets[4][2] - (0.952 + 0.952 - 0.93)).abs() < 1e-12);
    // A second round adds its own shortfall, never above α + (1 − α)/2.
    raise_targets(&mut targets, &[(4, 2, 0.5)], 0.95, m);
    assert!((targets[4][2] - 0.975).abs() < 1e-12);
    assert_eq!(targets[0], vec![0.952; 3]);
}

#[test]
fn the_plain_alpha_run_is_tried_on_a_verification_level_shortfall_and_kept_only_when_better() {
    // Named pairs alone (a 1 SE shortfall) are the rounds' business, not the fallback's.
    assert!(!needs_fallback(Some((0, 3))));
    assert!(needs_fallback(Some((1, 1))));
    // Passes stopped Infeasible: no tuning sample, no fallback.
    assert!(!needs_fallback(None));
    assert!(scores_better(Some((0, 2)), Some((1, 1))));
    assert!(scores_better(Some((1, 0)), Some((1, 1))));
    // Equal is not better: the margin run is kept.
    assert!(!scores_better(Some((1, 1)), Some((1, 1))));
    assert!(!scores_better(None, Some((1, 1))));
    assert!(!scores_better(Some((2, 0)), Some((1, 5))));
}
