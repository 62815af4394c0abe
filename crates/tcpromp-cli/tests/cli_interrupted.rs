//! A long run killed midway leaves no complete-looking result: every file it wrote is whole
//! (written atomically, `tcpromp::io::write_atomic`), and the report that closes the run is absent.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Visible files under `dir`, recursively (the atomic writer's temporaries are hidden).
fn visible_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        let hidden = e.file_name().to_string_lossy().starts_with('.');
        if p.is_dir() {
            out.extend(visible_files(&p));
        } else if !hidden {
            out.push(p);
        }
    }
    out
}

/// A file is whole when its format's closing part is there.
fn assert_whole(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let name = path.display();
    match path.extension().and_then(|e| e.to_str()) {
        Some("json") => {
            serde_json::from_str::<serde_json::Value>(&text)
                .unwrap_or_else(|e| panic!("{name} is not whole JSON: {e}"));
        }
        Some("csv") => {
            assert!(text.ends_with('\n'), "{name} does not end with a newline");
            let mut lines = text.lines();
            let n = lines.next().unwrap_or_default().split(',').count();
            // Quoted fields may hold commas: only unquoted rows are counted.
            for (i, l) in lines.enumerate().filter(|(_, l)| !l.contains('"')) {
                assert_eq!(l.split(',').count(), n, "{name} line {}: {l}", i + 2);
            }
        }
        Some("svg") => assert!(text.trim_end().ends_with("</svg>"), "{name} is cut"),
        Some("html") => assert!(text.trim_end().ends_with("</html>"), "{name} is cut"),
        _ => assert!(!text.is_empty(), "{name} is empty"),
    }
}

/// Starts `experiment paper --quick`, kills it `delay` after its first result file appears, and
/// checks what is left.
fn kill_midway(delay: Duration) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_tcpromp"))
        .args([
            "experiment",
            "paper",
            "--quick",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the tcpromp binary runs");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before it could be killed midway");
        }
        if !visible_files(&out).is_empty() {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "no result file after 600 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(delay);
    if let Some(status) = child.try_wait().unwrap() {
        panic!("the run ended ({status}) before it could be killed midway");
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "{status}");
    let files = visible_files(&out);
    assert!(!files.is_empty());
    for f in &files {
        assert_whole(f);
    }
    assert!(
        !files
            .iter()
            .any(|f| f.file_name().unwrap() == "report.html"),
        "a killed run left the closing report: {files:?}"
    );
}

/// Killed at three moments of the run (right after its first file, then later, while it writes
/// others): every file left is whole and the closing report is absent.
#[test]
fn experiment_killed_midway_leaves_only_whole_files_and_no_report() {
    for ms in [0, 150, 600] {
        kill_midway(Duration::from_millis(ms));
    }
}
