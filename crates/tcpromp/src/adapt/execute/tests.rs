//! Tests of the online stage's mode order and applied threshold.

use super::*;

#[test]
fn efficient_order_keeps_the_previous_mode_then_the_widely_usable_then_the_cheap() {
    let modes = [(Mode::Above, 1.5), (Mode::Left, 1.2), (Mode::Right, 3.0)];
    // Usable everywhere alike: cheapest first (left 1.2, above 1.5, right 3.0).
    assert_eq!(efficient_order(&modes, &[2, 2, 2], None), vec![1, 0, 2]);
    // The previous segment's mode comes first whatever its cost.
    assert_eq!(
        efficient_order(&modes, &[2, 2, 2], Some(Mode::Right)),
        vec![2, 1, 0]
    );
    // A mode usable in more segments beats a cheaper one usable in fewer.
    assert_eq!(efficient_order(&modes, &[3, 1, 2], None), vec![0, 2, 1]);
    // A previous mode that is not usable here changes nothing.
    let two = [(Mode::Left, 2.0), (Mode::Right, 1.0)];
    assert_eq!(
        efficient_order(&two, &[0, 1, 1], Some(Mode::Above)),
        vec![1, 0]
    );
    // Unknown cost (+∞) goes last among equals.
    let unknown = [(Mode::Left, f64::INFINITY), (Mode::Right, 4.0)];
    assert_eq!(efficient_order(&unknown, &[0, 1, 1], None), vec![1, 0]);
}

#[test]
fn an_inseparable_threshold_is_dropped_only_after_half_the_budget() {
    // Budget 100 resamples (attempts 0..=100): the mode's own threshold up to attempt 50.
    assert_eq!(applied_threshold(6, false, 0, 100), 6);
    assert_eq!(applied_threshold(6, false, 50, 100), 6);
    assert_eq!(applied_threshold(6, false, 51, 100), 0);
    assert_eq!(applied_threshold(6, false, 100, 100), 0);
    // A separable threshold is never dropped.
    assert_eq!(applied_threshold(6, true, 100, 100), 6);
}
