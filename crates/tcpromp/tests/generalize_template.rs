//! Via-point generalisation (paper §2.1.1): reproduction of the demonstration, translation
//! invariance, via-points of both variants, orientation invariants, and the error cases.

mod common;

use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;
use tcpromp::demo::{self, Mode, SyntheticDemonstrator, Trajectory};
use tcpromp::generalize::{MotionGenerator, Task, Template, Variant, ViaPointGeneralizer};
use tcpromp::metrics::via_point_errors;

/// Tolerances, in one place.
mod tol {
    /// Identities that hold up to rounding (reproduction, translation), m or quaternion units.
    pub const EXACT: f64 = 1e-12;
    /// The exact variant passes through every via-point (issue 3: 1e-9 m).
    pub const VIA_M: f64 = 1e-9;
    /// Largest rotation between consecutive output orientations, rad: the demonstration's own
    /// steps are below 0.1 rad; a new start/end orientation adds at most (its angle)/(T−1).
    pub const STEP_ROTATION_RAD: f64 = 0.25;
}

fn demonstration(mode: Mode, seed: u64) -> Trajectory {
    demo::prepare(
        &SyntheticDemonstrator::new(mode).generate(seed).unwrap(),
        30,
    )
    .unwrap()
}

#[test]
fn generalising_to_the_demonstrations_own_start_and_end_reproduces_it() {
    for mode in Mode::ALL {
        let d = demonstration(mode, 7);
        let out = ViaPointGeneralizer::default()
            .generate(&d, &Task::new(d.start(), d.end()))
            .unwrap();
        assert_eq!(out.times_s, d.times_s);
        for (p, q) in out.positions.iter().zip(&d.positions) {
            assert!((p - q).norm() < tol::EXACT, "{mode}");
        }
        let (oo, od) = (out.orientations.unwrap(), d.orientations.unwrap());
        for (a, b) in oo.iter().zip(&od) {
            assert!(a.angle_to(b) < 1e-9, "{mode}");
        }
    }
}

#[test]
fn a_common_shift_of_start_and_end_shifts_the_trajectory() {
    let d = demonstration(Mode::Left, 3);
    let t = Template::from_trajectory(&d).unwrap();
    let shift = Vector3::new(-0.07, 0.11, 0.03);
    let a = t
        .generate(&Task::new(d.start(), d.end()), Variant::Paper)
        .unwrap();
    let b = t
        .generate(
            &Task::new(d.start() + shift, d.end() + shift),
            Variant::Paper,
        )
        .unwrap();
    for (p, q) in a.positions.iter().zip(&b.positions) {
        assert!((q - p - shift).norm() < tol::EXACT);
    }
}

#[test]
fn the_paper_variant_is_exact_when_the_via_point_lies_along_the_shape() {
    let d = demonstration(Mode::Above, 7);
    let t = Template::from_trajectory(&d).unwrap();
    let step = t.position.feature_step();
    let (start, end) = (d.start() + Vector3::new(0.02, 0.0, 0.0), d.end());
    let via = t.position.base_point(&start, &end, step) + t.position.shape[step] * 1.7;
    let task = Task::new(start, end).with_via(step, via);
    for variant in [Variant::Paper, Variant::Exact] {
        let out = t.generate(&task, variant).unwrap();
        let err = via_point_errors(&out.positions, &task.via_points).unwrap()[0];
        assert!(err < tol::VIA_M, "{variant:?}: {err}");
    }
    // A via-point off that direction: the paper's scalar k misses it, the exact variant does not.
    let off = via + Vector3::new(0.0, 0.08, 0.0);
    let task = Task::new(start, end).with_via(step, off);
    let paper = t.generate(&task, Variant::Paper).unwrap();
    let exact = t.generate(&task, Variant::Exact).unwrap();
    assert!((paper.positions[step] - off).norm() > 0.01);
    assert!((exact.positions[step] - off).norm() < tol::VIA_M);
}

#[test]
fn orientation_invariants_hold_for_new_start_and_end_orientations() {
    let d = demonstration(Mode::Right, 5);
    let mut task = Task::new(d.start(), d.end() + Vector3::new(0.0, 0.05, 0.0));
    let q_start = UnitQuaternion::from_euler_angles(3.0, 0.2, -0.4);
    let q_end = UnitQuaternion::from_euler_angles(-3.0, -0.1, 0.6);
    task.start_orientation = Some(q_start);
    task.end_orientation = Some(q_end);
    let out = ViaPointGeneralizer::default().generate(&d, &task).unwrap();
    let o = out.orientations.unwrap();
    assert!(o[0].angle_to(&q_start) < 1e-9);
    assert!(o[29].angle_to(&q_end) < 1e-9);
    for w in o.windows(2) {
        assert!((w[0].quaternion().norm() - 1.0).abs() < tol::EXACT);
        assert!(w[0].coords.dot(&w[1].coords) >= 0.0, "sign continuity");
        assert!(w[0].angle_to(&w[1]) < tol::STEP_ROTATION_RAD);
    }
}

#[test]
fn error_cases_are_reported_not_panics() {
    let d = demonstration(Mode::Above, 7);
    let t = Template::from_trajectory(&d).unwrap();
    let base = Task::new(d.start(), d.end());
    let p = Vector3::new(0.4, 0.0, 0.3);
    for step in [0, 29, 40] {
        let e = t
            .generate(&base.clone().with_via(step, p), Variant::Exact)
            .unwrap_err();
        assert!(e.to_string().contains("not inside 1..=28"), "{e}");
    }
    let e = t
        .generate(
            &base.clone().with_via(10, p).with_via(10, p),
            Variant::Paper,
        )
        .unwrap_err();
    assert!(e.to_string().contains("two via-points"), "{e}");
    let e = t
        .generate(
            &base.clone().with_via(10, Vector3::new(f64::NAN, 0.0, 0.0)),
            Variant::Paper,
        )
        .unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    // A straight demonstration has no shape modulation to scale.
    let straight = Trajectory::new(
        (0..30).map(|i| i as f64).collect(),
        (0..30)
            .map(|i| Vector3::new(0.01 * i as f64, 0.0, 0.0))
            .collect(),
        None,
    )
    .unwrap();
    let ts = Template::from_trajectory(&straight).unwrap();
    let e = ts
        .generate(
            &Task::new(Vector3::zeros(), Vector3::x()).with_via(12, p),
            Variant::Exact,
        )
        .unwrap_err();
    assert!(e.to_string().contains("no shape modulation"), "{e}");
    // ... but a via-point on its line is already met.
    let on_line =
        Task::new(Vector3::zeros(), Vector3::x()).with_via(12, Vector3::new(12.0 / 29.0, 0.0, 0.0));
    assert!(ts.generate(&on_line, Variant::Paper).is_ok());
    // A demonstration that ends where it starts has no elementary line.
    let closed = Trajectory::new(
        vec![0.0, 1.0, 2.0],
        vec![Vector3::zeros(), Vector3::x(), Vector3::zeros()],
        None,
    )
    .unwrap();
    let e = Template::from_trajectory(&closed).unwrap_err();
    assert!(e.to_string().contains("coincide"), "{e}");
}

proptest! {
    #![proptest_config(common::proptest_config(64))]

    #[test]
    fn the_exact_variant_passes_through_every_via_point(
        mode in prop::sample::select(Mode::ALL.to_vec()),
        seed in 0u64..50,
        start_shift in prop::array::uniform3(-0.1f64..0.1),
        end_shift in prop::array::uniform3(-0.1f64..0.1),
        offsets in prop::collection::vec(prop::array::uniform3(-0.1f64..0.1), 1..4),
        steps in prop::collection::btree_set(6usize..24, 3),
    ) {
        let d = demonstration(mode, seed);
        let t = Template::from_trajectory(&d).unwrap();
        let start = d.start() + Vector3::from(start_shift);
        let end = d.end() + Vector3::from(end_shift);
        let mut task = Task::new(start, end);
        for (step, off) in steps.iter().zip(&offsets) {
            task = task.with_via(*step, d.positions[*step] + Vector3::from(*off));
        }
        let out = t.generate(&task, Variant::Exact).unwrap();
        for err in via_point_errors(&out.positions, &task.via_points).unwrap() {
            prop_assert!(err < tol::VIA_M, "via error {}", err);
        }
        prop_assert!((out.positions[0] - start).norm() < tol::EXACT);
        prop_assert!((out.positions[29] - end).norm() < tol::EXACT);
        // Both variants keep the start and end; the paper variant's via error is finite.
        let paper = t.generate(&task, Variant::Paper).unwrap();
        prop_assert!((paper.positions[0] - start).norm() < tol::EXACT);
        prop_assert!(via_point_errors(&paper.positions, &task.via_points).unwrap().iter().all(|e| e.is_finite()));
    }
}
