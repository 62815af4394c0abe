//! Forward kinematics against independent references: the FK test vectors computed with numpy
//! from the URDF (`tests/data/xarm7_fk_test_vectors.json`, copied from `shared/reference`), the
//! reference URDFs loaded through urdf-rs, and the official modified-DH table implemented here
//! with plain 4 × 4 arrays as a slow oracle.

use nalgebra::{Isometry3, Matrix4, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

mod common;
use tcpromp::robot::{Chain, xarm7, xarm7_gripper};

/// Tolerances named in one place.
mod tol {
    /// Built-in (exact π/2) vs the exact-π/2 vectors, and URDF-loaded vs the 1.5708 vectors (m and
    /// rotation-matrix entries); issue 2 asks ≤ 1e-9 m.
    pub const VECTORS: f64 = 1e-9;
    /// Built-in (exact π/2) vs the URDF's rounded 1.5708: xarm7_kinematics.md measured 4.7e-6 m.
    pub const ROUNDED_HALF_PI: f64 = 1e-5;
    /// Rotation angle of the same: seven joint rolls each off by 1.5708 − π/2 = 3.67e-6 rad add
    /// up to at most 2.6e-5 rad.
    pub const ROUNDED_HALF_PI_ROTATION_RAD: f64 =
        7.0 * (URDF_HALF_PI - std::f64::consts::FRAC_PI_2);
    /// The URDF writes π/2 as 1.5708.
    #[allow(clippy::approx_constant)]
    const URDF_HALF_PI: f64 = 1.5708;
    /// Built-in vs the modified-DH oracle, both exact π/2 in float64.
    pub const DH_ORACLE: f64 = 1e-12;
}

#[derive(serde::Deserialize)]
struct Vectors {
    cases: Vec<Case>,
}

#[derive(serde::Deserialize)]
struct Case {
    q: Vec<f64>,
    link_origins_urdf_1p5708: Vec<[f64; 3]>,
    #[serde(rename = "T_link7_urdf_1p5708")]
    t_link7_urdf_1p5708: [[f64; 4]; 4],
    #[serde(rename = "T_link7_exact_halfpi")]
    t_link7_exact_halfpi: [[f64; 4]; 4],
}

fn vectors() -> Vectors {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/xarm7_fk_test_vectors.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `reference/<file>` in the shared folder (see `common::shared_path`), or `None` after the skip
/// notice.
fn shared_reference(file: &str) -> Option<PathBuf> {
    common::shared_path(&format!("reference/{file}"))
}

/// Largest entry-wise difference between a pose and a 4 × 4 homogeneous matrix.
fn pose_difference(pose: &Isometry3<f64>, t: &[[f64; 4]; 4]) -> f64 {
    let m: Matrix4<f64> = pose.to_homogeneous();
    let mut worst: f64 = 0.0;
    for (r, row) in t.iter().enumerate() {
        for (c, &v) in row.iter().enumerate() {
            worst = worst.max((m[(r, c)] - v).abs());
        }
    }
    worst
}

/// Checks link1..link7 origins and the link7 pose of `chain` against one case.
fn check_case(chain: &Chain, case: &Case, exact: bool, origin_tol: f64, pose_tol: f64) -> f64 {
    let k = chain.fk(&case.q).unwrap();
    let mut worst: f64 = 0.0;
    for (i, expected) in case.link_origins_urdf_1p5708.iter().enumerate() {
        let frame = chain.frame_index(&format!("link{}", i + 1)).unwrap();
        let d = (k.frames[frame].translation.vector - Vector3::from(*expected)).norm();
        assert!(d <= origin_tol, "q {:?} link{}: {d} m", case.q, i + 1);
        worst = worst.max(d);
    }
    let flange = &k.frames[chain.frame_index("link7").unwrap()];
    let t = if exact {
        &case.t_link7_exact_halfpi
    } else {
        &case.t_link7_urdf_1p5708
    };
    let d = pose_difference(flange, t);
    assert!(d <= pose_tol, "q {:?} flange pose: {d}", case.q);
    worst.max(d)
}

#[test]
fn builtin_matches_the_exact_half_pi_vectors() {
    let v = vectors();
    assert_eq!(v.cases.len(), 12);
    let mut worst_flange: f64 = 0.0;
    let mut worst_origin: f64 = 0.0;
    for chain in [xarm7(), xarm7_gripper()] {
        for case in &v.cases {
            let k = chain.fk(&case.q).unwrap();
            let flange = &k.frames[chain.frame_index("link7").unwrap()];
            let d = pose_difference(flange, &case.t_link7_exact_halfpi);
            assert!(d <= tol::VECTORS, "q {:?}: flange differs by {d}", case.q);
            worst_flange = worst_flange.max(d);
            // The vectors give link origins only for the URDF's rounded 1.5708.
            worst_origin = worst_origin.max(check_case(
                &chain,
                case,
                true,
                tol::ROUNDED_HALF_PI,
                tol::VECTORS,
            ));
        }
    }
    eprintln!(
        "built-in vs exact-pi/2 flange poses: max {worst_flange:.2e}; link origins vs the \
         rounded-1.5708 vectors: max {worst_origin:.2e} m"
    );
}

#[test]
fn urdf_files_match_the_rounded_vectors() {
    let v = vectors();
    for file in ["xarm7.urdf", "xarm7_gripper.urdf"] {
        let Some(path) = shared_reference(file) else {
            return;
        };
        let chain = Chain::from_urdf_file(&path, None).unwrap();
        assert_eq!(chain.n_dofs(), 7, "{file}");
        let mut worst: f64 = 0.0;
        for case in &v.cases {
            worst = worst.max(check_case(&chain, case, false, tol::VECTORS, tol::VECTORS));
        }
        eprintln!("{file} via urdf-rs vs rounded-1.5708 vectors: max {worst:.2e}");
    }
}

#[test]
fn urdf_gripper_tool_point_matches_the_builtin() {
    let Some(path) = shared_reference("xarm7_gripper.urdf") else {
        return;
    };
    let from_file = Chain::from_urdf_file(&path, None).unwrap();
    assert_eq!(from_file.frame_names()[from_file.tool_frame()], "link_tcp");
    // The finger joints are a side branch: not in the chain.
    assert!(from_file.frame_index("left_finger").is_none());
    let builtin = xarm7_gripper();
    for case in &vectors().cases {
        let a = *from_file.fk(&case.q).unwrap().tool();
        let b = *builtin.fk(&case.q).unwrap().tool();
        let d = (a.translation.vector - b.translation.vector).norm();
        assert!(d <= tol::ROUNDED_HALF_PI, "q {:?}: {d}", case.q);
        let angle = a.rotation.angle_to(&b.rotation);
        assert!(
            angle <= tol::ROUNDED_HALF_PI_ROTATION_RAD,
            "q {:?}: {angle} rad",
            case.q
        );
    }
    // A named tip overrides the default.
    let flange = Chain::from_urdf_file(&path, Some("link7")).unwrap();
    assert_eq!(flange.frame_names().last().unwrap(), "link7");
}

type Mat4 = [[f64; 4]; 4];

fn mat_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                c[i][j] += a[i][k] * b[k][j];
            }
        }
    }
    c
}

/// Craig's modified DH transform: RotX(alpha) · TransX(a) · RotZ(theta) · TransZ(d).
fn mdh(alpha: f64, a: f64, theta: f64, d: f64) -> Mat4 {
    let (sa, ca) = alpha.sin_cos();
    let (st, ct) = theta.sin_cos();
    let rot_x = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, ca, -sa, 0.0],
        [0.0, sa, ca, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let trans_x = [
        [1.0, 0.0, 0.0, a],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let rot_z = [
        [ct, -st, 0.0, 0.0],
        [st, ct, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let trans_z = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, d],
        [0.0, 0.0, 0.0, 1.0],
    ];
    mat_mul(&mat_mul(&mat_mul(&rot_x, &trans_x), &rot_z), &trans_z)
}

/// The official modified-DH table of the xArm7 (ufactory_docs, xarm7_kinematics.md), in metres:
/// (alpha, a, d) per joint, theta = q, no offsets.
const MDH_TABLE: [(f64, f64, f64); 7] = {
    use std::f64::consts::FRAC_PI_2 as H;
    [
        (0.0, 0.0, 0.267),
        (-H, 0.0, 0.0),
        (H, 0.0, 0.293),
        (H, 0.0525, 0.0),
        (H, 0.0775, 0.3425),
        (H, 0.0, 0.0),
        (-H, 0.076, 0.097),
    ]
};

/// World frames of link1..link7 by the DH table.
fn dh_frames(q: &[f64]) -> Vec<Mat4> {
    let mut t = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    MDH_TABLE
        .iter()
        .zip(q)
        .map(|(&(alpha, a, d), &theta)| {
            t = mat_mul(&t, &mdh(alpha, a, theta, d));
            t
        })
        .collect()
}

#[test]
fn builtin_matches_the_modified_dh_oracle_on_random_configurations() {
    let chain = xarm7_gripper();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        let q: Vec<f64> = chain
            .limits()
            .iter()
            .map(|&(lo, hi)| rng.random_range(lo..=hi))
            .collect();
        let k = chain.fk(&q).unwrap();
        for (i, t) in dh_frames(&q).iter().enumerate() {
            let d = pose_difference(&k.frames[i + 1], t);
            assert!(d <= tol::DH_ORACLE, "q {q:?} link{}: {d}", i + 1);
            worst = worst.max(d);
        }
        // link_tcp is 0.172 m along the flange z axis.
        let t7 = dh_frames(&q)[6];
        let tcp = Vector3::new(
            t7[0][3] + 0.172 * t7[0][2],
            t7[1][3] + 0.172 * t7[1][2],
            t7[2][3] + 0.172 * t7[2][2],
        );
        let d = (k.tool().translation.vector - tcp).norm();
        assert!(d <= tol::DH_ORACLE, "q {q:?} tcp: {d}");
    }
    eprintln!("built-in vs modified-DH oracle, 500 random configurations: max {worst:.2e}");
}

/// The shared-folder rule: skip only where the folder is absent; under CI with the folder
/// present a missing reference fails.
#[test]
fn shared_reference_rule_fails_in_ci_and_skips_elsewhere() {
    use common::{SharedFile, shared_file_rule};
    assert_eq!(shared_file_rule(true, true, true), SharedFile::Present);
    assert_eq!(shared_file_rule(false, true, true), SharedFile::Present);
    assert_eq!(shared_file_rule(true, true, false), SharedFile::Fail);
    assert_eq!(shared_file_rule(true, false, false), SharedFile::Skip);
    assert_eq!(shared_file_rule(false, true, false), SharedFile::Skip);
    assert_eq!(shared_file_rule(false, false, false), SharedFile::Skip);
}
