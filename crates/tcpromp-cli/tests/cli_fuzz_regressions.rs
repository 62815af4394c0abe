//! Inputs the loader fuzzing (`scripts/fuzz/fuzz_loaders.py`, RELIABILITY.md) found, through the
//! binary: each must exit 2 with exactly one line on stderr naming the file or field, no panic
//! and no output left behind.

use std::path::Path;
use std::process::Command;

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
        .args(args)
        .output()
        .expect("the tcpromp binary runs")
}

fn bad_input(args: &[&str], needles: &[&str], output: &Path) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    // No other character a terminal may show as a line break (\r, \x0b, \x0c, ...).
    assert!(
        !err.trim_end().chars().any(char::is_control),
        "{args:?}: {err:?}"
    );
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks {n:?}: {err}");
    }
    assert!(!output.exists(), "{args:?} left {}", output.display());
}

/// `optimize --problem` with one basis entry 1e308 panicked ("the prior was validated positive
/// definite"): the prior's marginal σ overflowed after validation.
#[test]
fn optimize_problem_with_an_overflowing_basis_entry() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(format!("{REPO}/problems/one_obstacle.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (field, edit) in [("basis", 0), ("w_cov", 1)] {
        let mut w = v.clone();
        w[field][edit][0] = 1e308.into();
        let file = dir.path().join(format!("{field}.json"));
        std::fs::write(&file, serde_json::to_string(&w).unwrap()).unwrap();
        let out = dir.path().join("out.json");
        bad_input(
            &[
                "optimize",
                "--problem",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            &[field, "1e308"],
            &out,
        );
    }
}

/// A URDF whose XML error message spans two lines (quick-xml quotes the offending text) printed
/// two lines on stderr.
#[test]
fn urdf_with_a_multi_line_parser_message_gives_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.urdf");
    std::fs::write(
        &file,
        "<robot name=\"r\">\n  <link name=\"a\"/>\n  <joint name=\"j\" type=\"fixed\">\n  </joint[\n  <joint name=\"k\">\n</robot>\n",
    )
    .unwrap();
    bad_input(
        &["fk", "--robot", file.to_str().unwrap(), "--q", "0"],
        &["bad.urdf"],
        &dir.path().join("none"),
    );
}

/// A demonstration header quoted back with a `\x0c`, `\x0b` or `\r` from the file printed what a
/// terminal shows as two lines: control characters are escaped.
#[test]
fn control_characters_quoted_from_the_input_are_escaped() {
    let dir = tempfile::tempdir().unwrap();
    for (name, sep) in [("ff.csv", "\x0c"), ("vt.csv", "\x0b"), ("cr.csv", "\r")] {
        let file = dir.path().join(name);
        std::fs::write(
            &file,
            format!("t,x,y{sep}z,qw,qx,qy,qz\n0,0.3,0,0.2,0,1,0,0\n"),
        )
        .unwrap();
        let out = dir.path().join("g.csv");
        bad_input(
            &[
                "generalize",
                "--demo",
                file.to_str().unwrap(),
                "--start",
                "0.3,0.2,0.2",
                "--end",
                "0.3,-0.2,0.2",
                "--out",
                out.to_str().unwrap(),
            ],
            &[name, "header"],
            &out,
        );
    }
}
