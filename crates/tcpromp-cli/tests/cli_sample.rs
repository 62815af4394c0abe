//! `tcpromp sample` and `--format ros-json`: the files it writes, read back as a robot stack
//! would, and the limits checked from the points alone (reported velocities and accelerations,
//! and the difference quotients of positions and velocities over time_from_start).

use std::path::Path;
use std::process::{Command, Output};

const SCENES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes");

/// URDF velocity limit of every xArm7 joint (rad/s): the URDF's figure, not π.
#[allow(clippy::approx_constant)]
const XARM7_MAX_VELOCITY: f64 = 3.14;

/// Relative slack of the limit checks: time_from_start is rounded to the nanosecond.
const ROUNDING_SLACK: f64 = 1e-6;

fn tcpromp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
        .args(args)
        .output()
        .expect("the tcpromp binary runs")
}

fn ok(args: &[&str]) -> String {
    let out = tcpromp(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 7-joint ProMP from three variations of the shipped joint trajectory (q + c · sin(π s) on
/// every joint, c = −0.05, 0, 0.05 rad), so that its samples differ from its mean.
fn promp(dir: &Path) -> std::path::PathBuf {
    let shipped =
        std::fs::read_to_string(format!("{SCENES}/single_obstacle_above_joints.csv")).unwrap();
    let rows: Vec<Vec<f64>> = shipped
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let set = dir.join("set");
    std::fs::create_dir(&set).unwrap();
    for (k, c) in [-0.05, 0.0, 0.05].iter().enumerate() {
        let mut text = String::from("t,q1,q2,q3,q4,q5,q6,q7\n");
        for (i, r) in rows.iter().enumerate() {
            let bump = c * (std::f64::consts::PI * i as f64 / (rows.len() - 1) as f64).sin();
            let q: Vec<String> = r[1..].iter().map(|v| (v + bump).to_string()).collect();
            text.push_str(&format!("{},{}\n", r[0], q.join(",")));
        }
        std::fs::write(set.join(format!("v{k}.csv")), text).unwrap();
    }
    let p = dir.join("promp.json");
    ok(&["encode", "--trajectories", s(&set), "--out", s(&p)]);
    p
}

/// The CSV rows (without the header).
fn csv_rows(p: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t,q1,q2,q3,q4,q5,q6,q7"),
        "{}",
        p.display()
    );
    lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Reads a ROS JointTrajectory JSON with serde_json alone and checks it against the limits;
/// returns (times, positions) for further checks.
fn check_ros(p: &Path, max_acceleration: f64) -> (Vec<f64>, Vec<Vec<f64>>) {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    let names: Vec<&str> = v["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7"
        ]
    );
    assert_eq!(v["header"]["stamp"]["sec"], 0);
    let vec_of = |x: &serde_json::Value| -> Vec<f64> {
        let a = x.as_array().unwrap();
        a.iter().map(|e| e.as_f64().unwrap()).collect()
    };
    let mut times = Vec::new();
    let (mut q, mut qd, mut qdd) = (Vec::new(), Vec::new(), Vec::new());
    for point in v["points"].as_array().unwrap() {
        let t = &point["time_from_start"];
        let nanosec = t["nanosec"].as_u64().unwrap();
        assert!(nanosec < 1_000_000_000);
        times.push(t["sec"].as_u64().unwrap() as f64 + nanosec as f64 * 1e-9);
        for (key, out) in [
            ("positions", &mut q),
            ("velocities", &mut qd),
            ("accelerations", &mut qdd),
        ] {
            let values = vec_of(&point[key]);
            assert_eq!(values.len(), 7, "{key}");
            out.push(values);
        }
        assert!(point["effort"].as_array().unwrap().is_empty());
    }
    assert!(times.len() >= 2 && times[0] == 0.0);
    let v_max = XARM7_MAX_VELOCITY * (1.0 + ROUNDING_SLACK);
    let a_max = max_acceleration * (1.0 + ROUNDING_SLACK);
    for i in 0..times.len() {
        for d in 0..7 {
            assert!(qd[i][d].abs() <= v_max, "{}: q̇ {i},{d}", p.display());
            assert!(qdd[i][d].abs() <= a_max, "{}: q̈ {i},{d}", p.display());
        }
        if i + 1 < times.len() {
            let dt = times[i + 1] - times[i];
            assert!(dt > 0.0, "time_from_start must increase");
            for d in 0..7 {
                let v = (q[i + 1][d] - q[i][d]).abs() / dt;
                let a = (qd[i + 1][d] - qd[i][d]).abs() / dt;
                assert!(v <= v_max, "{}: Δq/Δt {v} at {i},{d}", p.display());
                assert!(a <= a_max, "{}: Δq̇/Δt {a} at {i},{d}", p.display());
            }
        }
    }
    // Rest to rest.
    let last = times.len() - 1;
    assert!(qd[0].iter().chain(&qd[last]).all(|v| v.abs() < 1e-12));
    (times, q)
}

#[test]
fn sample_writes_mean_and_seeded_samples_with_ros_trajectories_within_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let promp = promp(dir.path());
    let out = dir.path().join("samples");
    let text = ok(&[
        "sample",
        "--promp",
        s(&promp),
        "--mean",
        "--n",
        "3",
        "--seed",
        "5",
        "--out",
        s(&out),
        "--format",
        "ros-json",
    ]);
    assert!(text.contains("wrote 8 files"), "{text}");
    let mean = csv_rows(&out.join("mean.csv"));
    assert_eq!(mean.len(), 30);
    for name in ["mean", "sample_000", "sample_001", "sample_002"] {
        let rows = csv_rows(&out.join(format!("{name}.csv")));
        let (times, q) = check_ros(&out.join(format!("{name}.ros.json")), 2.0);
        // The same points in both files; the CSV at uniform phase over the same duration.
        assert_eq!(q.len(), rows.len());
        for (a, b) in q.iter().zip(&rows) {
            assert!(
                a.iter()
                    .zip(&b[1..])
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{name}"
            );
        }
        let duration = *times.last().unwrap();
        assert!((rows.last().unwrap()[0] - duration).abs() < 1e-6, "{name}");
        assert!((rows[15][0] - duration * 15.0 / 29.0).abs() < 1e-9);
        if name != "mean" {
            let moved = rows
                .iter()
                .zip(&mean)
                .map(|(a, b)| (a[3] - b[3]).abs())
                .fold(0.0, f64::max);
            assert!(moved > 1e-4, "{name} equals the mean");
        }
    }
    // The ProMP's mean passes through the three variations' middle one: the shipped trajectory,
    // which the ground-truth check passes.
    let check = tcpromp(&[
        "check",
        "--scene",
        &format!("{SCENES}/single_obstacle.toml"),
        "--trajectory",
        s(&out.join("mean.csv")),
    ]);
    assert_eq!(check.status.code(), Some(0), "{check:?}");
    // Same seed, same files; another seed, other samples.
    let again = dir.path().join("again");
    ok(&[
        "sample",
        "--promp",
        s(&promp),
        "--n",
        "3",
        "--seed",
        "5",
        "--out",
        s(&again),
    ]);
    for f in ["sample_000.csv", "sample_002.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap()
        );
    }
    assert!(!again.join("mean.csv").exists() && !again.join("sample_000.ros.json").exists());
    let other = dir.path().join("other");
    ok(&[
        "sample",
        "--promp",
        s(&promp),
        "--n",
        "1",
        "--seed",
        "6",
        "--out",
        s(&other),
    ]);
    assert_ne!(
        std::fs::read(out.join("sample_000.csv")).unwrap(),
        std::fs::read(other.join("sample_000.csv")).unwrap()
    );
}

#[test]
fn a_requested_duration_is_kept_or_refused_by_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let promp = promp(dir.path());
    let long = dir.path().join("long");
    ok(&[
        "sample",
        "--promp",
        s(&promp),
        "--mean",
        "--steps",
        "60",
        "--duration",
        "20",
        "--max-acceleration",
        "5",
        "--out",
        s(&long),
        "--format",
        "ros-json",
    ]);
    let (times, q) = check_ros(&long.join("mean.ros.json"), 5.0);
    assert_eq!(q.len(), 60);
    assert!((times.last().unwrap() - 20.0).abs() < 1e-9);
    let short = dir.path().join("short");
    let out = tcpromp(&[
        "sample",
        "--promp",
        s(&promp),
        "--mean",
        "--duration",
        "0.05",
        "--out",
        s(&short),
        "--format",
        "ros-json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("0.05 s is shorter than") && err.contains("limit") && err.contains("joint"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        !short.exists(),
        "a refused duration leaves no folder behind"
    );
}

#[test]
fn ik_path_writes_the_ros_form_beside_an_unchanged_csv() {
    let dir = tempfile::tempdir().unwrap();
    let tool = format!("{SCENES}/single_obstacle_above_tool.csv");
    let plain = dir.path().join("plain.csv");
    let with_ros = dir.path().join("joints.csv");
    ok(&["ik-path", "--poses", &tool, "--out", s(&plain)]);
    let text = ok(&[
        "ik-path",
        "--poses",
        &tool,
        "--out",
        s(&with_ros),
        "--format",
        "ros-json",
        "--max-acceleration",
        "3",
    ]);
    assert!(
        text.contains("joints.ros.json") && text.contains("rest to rest"),
        "{text}"
    );
    assert_eq!(
        std::fs::read(&plain).unwrap(),
        std::fs::read(&with_ros).unwrap()
    );
    let (_, q) = check_ros(&dir.path().join("joints.ros.json"), 3.0);
    let rows = csv_rows(&with_ros);
    assert!(q.iter().zip(&rows).all(|(a, b)| a[..] == b[1..]));
    // --duration belongs to the ROS timing.
    let out = tcpromp(&[
        "ik-path",
        "--poses",
        &tool,
        "--out",
        s(&dir.path().join("x.csv")),
        "--duration",
        "5",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--format ros-json"));
    assert!(!dir.path().join("x.csv").exists());
}
