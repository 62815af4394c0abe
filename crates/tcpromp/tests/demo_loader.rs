//! Every loader error case of issue 3, each naming the line; sign continuity; the preprocessing
//! invariants.

mod common;

use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;
use tcpromp::demo::{
    Trajectory, enforce_sign_continuity, load_csv, moving_average, parse_camera_to_base, parse_csv,
    prepare, resample, to_csv,
};

const HEADER: &str = "t,x,y,z,qw,qx,qy,qz";

/// `n` valid rows (t = 0.1 i, gripper down).
fn rows(n: usize) -> Vec<String> {
    (0..n)
        .map(|i| {
            format!(
                "{:.2},{:.3},0.0,0.1,0,1,0,0",
                i as f64 * 0.1,
                0.25 + 0.03 * i as f64
            )
        })
        .collect()
}

fn file(lines: &[String]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    for l in lines {
        s.push_str(l);
        s.push('\n');
    }
    s
}

/// Parses, expecting an error whose message names `demo.csv:LINE` and contains `needle`.
fn expect_error(text: &str, line: usize, needle: &str) {
    let err = parse_csv(text, "demo.csv").unwrap_err().to_string();
    assert!(
        err.starts_with(&format!("demo.csv:{line}:")),
        "expected line {line}: {err}"
    );
    assert!(err.contains(needle), "expected {needle:?} in {err}");
}

/// `expect_error` on the 12-row file whose row `index` is replaced by `row`.
fn expect_row_error(index: usize, row: &str, line: usize, needle: &str) {
    let mut l = rows(12);
    l[index] = row.into();
    expect_error(&file(&l), line, needle);
}

#[test]
fn a_valid_file_loads_with_comments_and_blank_lines() {
    let mut lines = rows(12);
    lines.insert(3, String::new());
    lines.insert(5, "# a comment".into());
    let tr = parse_csv(&file(&lines), "demo.csv").unwrap();
    assert_eq!(tr.len(), 12);
    assert!((tr.positions[11].x - 0.58).abs() < 1e-12);
}

#[test]
fn header_errors() {
    expect_error("", 0, "empty file");
    expect_error("t,x,y,z,qx,qy,qz,qw\n", 1, "expected the header");
    expect_error(&format!("{}\n", rows(1)[0]), 1, "expected the header");
}

#[test]
fn column_count_number_and_finiteness_errors_name_the_line() {
    expect_row_error(4, "0.4,0.3,0.0,0.1,0,1,0", 6, "7 columns");
    expect_row_error(2, "0.2,abc,0.0,0.1,0,1,0,0", 4, "column x");
    expect_row_error(7, "0.7,0.3,NaN,0.1,0,1,0,0", 9, "not finite");
    expect_row_error(8, "0.8,0.3,0.0,inf,0,1,0,0", 10, "not finite");
}

#[test]
fn time_must_strictly_increase() {
    // equal to the previous time
    expect_row_error(5, "0.4,0.4,0.0,0.1,0,1,0,0", 7, "strictly increase");
    // earlier
    expect_row_error(6, "0.1,0.4,0.0,0.1,0,1,0,0", 8, "not after 0.5 s on line 7");
}

#[test]
fn at_least_ten_samples() {
    expect_error(&file(&rows(9)), 0, "at least 10");
    assert!(parse_csv(&file(&rows(10)), "demo.csv").is_ok());
}

#[test]
fn quaternion_norm_is_checked_then_normalised() {
    let mut l = rows(12);
    l[3] = "0.3,0.3,0.0,0.1,0,1.0009,0,0".into(); // within 1e-3 of 1
    let tr = parse_csv(&file(&l), "demo.csv").unwrap();
    let q = tr.orientations.unwrap()[3];
    assert!((q.quaternion().norm() - 1.0).abs() < 1e-15);
    expect_row_error(3, "0.3,0.3,0.0,0.1,0,1.002,0,0", 5, "norm 1.002");
    expect_row_error(3, "0.3,0.3,0.0,0.1,0,0,0,0", 5, "norm 0.000000");
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let err = load_csv(std::path::Path::new("/nonexistent/demo-xyz.csv")).unwrap_err();
    assert!(err.to_string().contains("demo-xyz.csv"), "{err}");
}

#[test]
fn camera_transform_errors() {
    let e = parse_camera_to_base("[[1,0,0,0],[0,1,0,0],[0,0,1,0]]", "cam.json").unwrap_err();
    assert!(e.to_string().contains("3 rows"), "{e}");
    let e =
        parse_camera_to_base("[[1,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]", "cam.json").unwrap_err();
    assert!(e.to_string().contains("row 1"), "{e}");
    let e =
        parse_camera_to_base("[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]", "cam.json").unwrap_err();
    assert!(e.to_string().contains("row 4"), "{e}");
    let e = parse_camera_to_base("1,0,0,0\n0,1,0,0\n0,0,-1,0\n0,0,0,1\n", "cam.csv").unwrap_err();
    assert!(e.to_string().contains("not a rotation"), "{e}");
    let e = parse_camera_to_base("1,0,0,0\n0,1,x,0\n", "cam.csv").unwrap_err();
    assert!(e.to_string().starts_with("cam.csv:2:"), "{e}");
    let e = parse_camera_to_base("[[1,0", "cam.json").unwrap_err();
    assert!(e.to_string().contains("JSON"), "{e}");
}

#[test]
fn sign_flips_are_undone_before_filtering() {
    let n = 20;
    let q = |i: usize| UnitQuaternion::from_euler_angles(0.01 * i as f64, 0.0, 0.0);
    let orientations: Vec<_> = (0..n)
        .map(|i| {
            if i % 3 == 1 {
                UnitQuaternion::new_unchecked(-q(i).into_inner())
            } else {
                q(i)
            }
        })
        .collect();
    let tr = Trajectory::new(
        (0..n).map(|i| i as f64 * 0.1).collect(),
        (0..n)
            .map(|i| Vector3::new(i as f64 * 0.01, 0.0, 0.0))
            .collect(),
        Some(orientations.clone()),
    )
    .unwrap();
    let out = prepare(&tr, 30).unwrap();
    let o = out.orientations.unwrap();
    for w in o.windows(2) {
        assert!(w[0].coords.dot(&w[1].coords) > 0.99);
    }
    // The filter averages rotations, not sign-flipped coordinates: the result stays on the path.
    for (k, qk) in o.iter().enumerate() {
        let angle = 0.01 * 19.0 * k as f64 / 29.0;
        assert!(qk.angle_to(&UnitQuaternion::from_euler_angles(angle, 0.0, 0.0)) < 1e-3);
    }
    let mut raw = orientations;
    enforce_sign_continuity(&mut raw);
    assert!(raw.windows(2).all(|w| w[0].coords.dot(&w[1].coords) >= 0.0));
}

fn arbitrary_trajectory() -> impl Strategy<Value = Trajectory> {
    (12usize..60).prop_flat_map(|n| {
        (
            proptest::collection::vec(0.01f64..0.2, n),
            proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), n),
            proptest::collection::vec((-0.3f64..0.3, -0.3f64..0.3, -0.3f64..0.3, any::<bool>()), n),
        )
            .prop_map(|(dts, ps, qs)| {
                let mut t = 0.0;
                let times = dts
                    .iter()
                    .map(|dt| {
                        t += dt;
                        t
                    })
                    .collect();
                let positions = ps
                    .iter()
                    .map(|(x, y, z)| Vector3::new(*x, *y, *z))
                    .collect();
                let orientations = qs
                    .iter()
                    .map(|(a, b, c, flip)| {
                        let q = UnitQuaternion::from_euler_angles(*a, *b, *c);
                        if *flip {
                            UnitQuaternion::new_unchecked(-q.into_inner())
                        } else {
                            q
                        }
                    })
                    .collect();
                Trajectory::new(times, positions, Some(orientations)).unwrap()
            })
    })
}

proptest! {
    #![proptest_config(common::proptest_config(48))]

    #[test]
    fn preprocessing_keeps_ends_unit_norm_and_uniform_time(tr in arbitrary_trajectory(), n_steps in 3usize..50) {
        let smoothed = moving_average(&tr, 5).unwrap();
        prop_assert!((smoothed.start() - tr.start()).norm() < 1e-12);
        prop_assert!((smoothed.end() - tr.end()).norm() < 1e-12);
        let out = resample(&smoothed, n_steps).unwrap();
        prop_assert_eq!(out.len(), n_steps);
        prop_assert!((out.start() - tr.start()).norm() < 1e-12);
        prop_assert!((out.end() - tr.end()).norm() < 1e-12);
        let dt = tr.duration_s() / (n_steps - 1) as f64;
        for (k, t) in out.times_s.iter().enumerate() {
            prop_assert!((t - k as f64 * dt).abs() < 1e-9);
        }
        for q in out.orientations.as_ref().unwrap() {
            prop_assert!((q.quaternion().norm() - 1.0).abs() < 1e-12);
        }
        // The CSV text round trip keeps 9 decimals.
        let back = parse_csv(&to_csv(&out), "round trip").map(|b| b.len());
        if n_steps >= 10 { prop_assert_eq!(back.unwrap(), n_steps); }
    }
}

proptest! {
    #![proptest_config(common::proptest_config(200))]

    /// Bad input never panics: arbitrary text, and valid files with one field replaced.
    #[test]
    fn arbitrary_input_gives_an_error_or_a_trajectory_never_a_panic(
        text in "(t,x,y,z,qw,qx,qy,qz\n)?([-0-9.,eEnaifNI# \n]{0,40}\n){0,14}",
        row in 0usize..12,
        col in 0usize..8,
        junk in "[-0-9.eEnaif]{0,6}",
    ) {
        let _ = parse_csv(&text, "fuzz");
        let _ = parse_camera_to_base(&text, "fuzz");
        let mut lines = rows(12);
        let mut fields: Vec<String> = lines[row].split(',').map(str::to_string).collect();
        fields[col] = junk;
        lines[row] = fields.join(",");
        if let Ok(tr) = parse_csv(&file(&lines), "fuzz") {
            prop_assert_eq!(tr.len(), 12);
        }
    }
}
