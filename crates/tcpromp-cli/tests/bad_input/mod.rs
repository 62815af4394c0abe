//! What every `cli_bad_input_*` test file shares: the bad input files, running the binary, and
//! one case's checks (exit code, one stderr line naming what and where, no panic, no output).
// Each test file compiles this module and uses a part of it.
#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

pub const SCENES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes");

pub fn scene() -> String {
    format!("{SCENES}/single_obstacle.toml")
}

pub fn tool_csv() -> String {
    format!("{SCENES}/single_obstacle_above_tool.csv")
}

pub fn joints_csv() -> String {
    format!("{SCENES}/single_obstacle_above_joints.csv")
}

/// A temporary folder holding the bad input files every case draws on.
pub struct Inputs {
    pub dir: tempfile::TempDir,
}

impl Inputs {
    pub fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let files: &[(&str, &str)] = &[
            ("empty.csv", ""),
            ("empty.toml", ""),
            ("empty.json", ""),
            ("bad.csv", "t,x,y\n0,1\nfoo\n"),
            ("bad.toml", "this is [not toml\n"),
            ("bad.json", "{\"a\": "),
            (
                "nan_tool.csv",
                "t,x,y,z,qw,qx,qy,qz\n0,NaN,0,0.1,1,0,0,0\n0.1,0.3,0,0.1,1,0,0,0\n",
            ),
            (
                "inf_tool.csv",
                "t,x,y,z,qw,qx,qy,qz\n0,inf,0,0.1,1,0,0,0\n0.1,0.3,0,0.1,1,0,0,0\n",
            ),
            ("j3.csv", "t,q1,q2,q3\n0,0,0,0\n0.1,0,0,0\n"),
            (
                "jnan.csv",
                "t,q1,q2,q3,q4,q5,q6,q7\n0,0,0,0,0,0,0,NaN\n0.1,0,0,0,0,0,0,0\n",
            ),
            (
                "radius_nan.toml",
                "[[obstacles]]\ntype = \"sphere\"\ncenter = [0.3, 0.0, 0.3]\nradius = nan\n",
            ),
            ("empty.urdf", ""),
            ("bad.urdf", "<robot"),
            ("cam3.json", "[[1,0,0],[0,1,0]]"),
            (
                "cam_scaled.json",
                "[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]",
            ),
        ];
        for (name, text) in files {
            std::fs::write(dir.path().join(name), text).unwrap();
        }
        std::fs::create_dir(dir.path().join("folder")).unwrap();
        // Ten tool samples 5 m away: well formed, out of the arm's reach.
        let mut far = String::from("t,x,y,z,qw,qx,qy,qz\n");
        for i in 0..10 {
            far.push_str(&format!("{},{},0,0.1,0,1,0,0\n", f64::from(i) * 0.1, 5.0));
        }
        std::fs::write(dir.path().join("far_tool.csv"), far).unwrap();
        // A small ProMP with 3 joints (the scene's robot has 7).
        let promp3 = dir.path().join("promp3.json");
        let out = run(&[
            "encode",
            "--trajectories",
            &path(dir.path(), "j3.csv"),
            "--n-basis",
            "3",
            "--n-steps",
            "5",
            "--out",
            promp3.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{out:?}");
        Inputs { dir }
    }

    pub fn p(&self, name: &str) -> String {
        path(self.dir.path(), name)
    }
}

pub fn path(dir: &Path, name: &str) -> String {
    dir.join(name).to_str().unwrap().to_string()
}

pub fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
        .args(args)
        .output()
        .expect("the tcpromp binary runs")
}

/// Runs one case: the exit code, one stderr line containing every needle, no panic, and
/// `output` (if any) does not exist afterwards.
pub fn case(args: &[&str], code: i32, needles: &[&str], output: Option<&str>) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks {n:?}: {err}");
    }
    if let Some(o) = output {
        assert!(!Path::new(o).exists(), "{args:?} left {o}");
    }
}

/// The bad tool-pose files of [`Inputs`] every tool-pose reader refuses, with the needle of
/// its message (the file, and the line where there is one).
pub const BAD_TOOL_FILES: [(&str, &str); 7] = [
    ("missing.csv", "missing.csv"),
    ("folder", "folder"),
    ("empty.csv", "empty.csv"),
    ("bad.csv", "bad.csv:1"),
    ("nan_tool.csv", "nan_tool.csv:2"),
    ("inf_tool.csv", "inf_tool.csv:2"),
    ("j3.csv", "j3.csv:1"),
];

/// `generalize --demo DEMO --out OUT` from (0.25, 0, 0.1) to (0.55, 0, 0.1).
pub fn generalize<'a>(demo: &'a str, out: &'a str) -> Vec<&'a str> {
    let task = ["--start", "0.25,0,0.1", "--end", "0.55,0,0.1"];
    [&["generalize", "--demo", demo][..], &task, &["--out", out]].concat()
}

/// A bad-input case as a row of a table: the arguments after the command's shared ones, the
/// needles its one stderr line must contain, and the output that must not exist afterwards.
pub type Row<'a> = (&'a [&'a str], &'a [&'a str], Option<&'a str>);

/// Runs [`case`] with exit code 2 for every row, the row's arguments after `base`.
pub fn cases(base: &[&str], rows: &[Row<'_>]) {
    for (extra, needles, output) in rows {
        case(&[base, extra].concat(), 2, needles, *output);
    }
}

/// A shipped-like demonstration with one row moved to x = 1e308 (or `x` given).
pub fn demo_with_row_x(dir: &Path, x: &str) -> String {
    let mut text = String::from("t,x,y,z,qw,qx,qy,qz\n");
    for i in 0..12 {
        let row_x = if i == 5 {
            x.to_string()
        } else {
            format!("{}", 0.3 + 0.01 * f64::from(i))
        };
        text.push_str(&format!("{},{row_x},0,0.1,0,1,0,0\n", f64::from(i) * 0.1));
    }
    let p = dir.join(format!("demo_x{x}.csv"));
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}
