//! The README's CLI tour, run as written: every command of the `sh` blocks under "## A tour of
//! the CLI" is executed with the built binary, in a temporary folder, in order, and must end with
//! the exit code the README gives it.
//!
//! The rules the README states above its tour:
//! - `$T` is the binary (the README's `T="cargo run --release --"` line is skipped);
//! - a command ends with exit code 0 unless its trailing comment says `exit N`;
//! - `experiment` commands run with `--quick` here (the full runs take minutes to hours);
//! - shipped files (`scenes/`, `data/`, `problems/`) are found as from the repository root (the
//!   temporary folder links to them); a command naming `../shared/` runs only when that
//!   reference folder exists (beside the repository, or where `TCPROMP_SHARED` says), and is
//!   skipped with a notice otherwise.
//!
//! So adding a line to the tour is enough to have it tested.

use std::path::{Path, PathBuf};
use std::process::Command;

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

/// One tour command: its text (continuation lines joined) and the exit code the README expects.
#[derive(Debug)]
struct TourCommand {
    line: usize,
    text: String,
    exit_code: i32,
}

/// The commands of the `sh` blocks under the "A tour of the CLI" heading, up to the next `## `.
fn tour_commands(readme: &str) -> Vec<TourCommand> {
    let section = readme
        .split("\n## ")
        .find(|s| s.starts_with("A tour of the CLI"))
        .expect("the README has a section \"## A tour of the CLI\"");
    let first_line = readme[..readme.find(section).unwrap()].lines().count();
    let mut commands = Vec::new();
    let mut in_block = false;
    let mut pending: Option<(usize, String)> = None;
    for (i, raw) in section.lines().enumerate() {
        let trimmed = raw.trim();
        if trimmed.starts_with("```") {
            in_block = !in_block && trimmed == "```sh";
            continue;
        }
        if !in_block {
            continue;
        }
        let (start, mut text) = pending.take().unwrap_or((first_line + i, String::new()));
        if let Some(body) = trimmed.strip_suffix('\\') {
            text.push_str(body.trim_end());
            text.push(' ');
            pending = Some((start, text));
            continue;
        }
        text.push_str(trimmed);
        let (command, comment) = match text.find(" #") {
            Some(k) => (
                text[..k].trim().to_string(),
                text[k + 2..].trim().to_string(),
            ),
            None => (text.trim().to_string(), String::new()),
        };
        if command.is_empty() || command.starts_with('#') || command.starts_with("T=") {
            continue;
        }
        let exit_code = comment
            .split_whitespace()
            .collect::<Vec<_>>()
            .windows(2)
            .find(|w| w[0] == "exit")
            .and_then(|w| {
                w[1].trim_matches(|c: char| !c.is_ascii_digit())
                    .parse()
                    .ok()
            })
            .unwrap_or(0);
        commands.push(TourCommand {
            line: start,
            text: command,
            exit_code,
        });
    }
    commands
}

#[test]
fn the_tour_parser_reads_continuations_comments_and_exit_codes() {
    let readme = "# x\n\n## A tour of the CLI\n\ntext\n```sh\nT=\"cargo run --\"\n# a comment\n\
                  $T a --b 1 \\\n   --c 2          # exit 0 only when clear\n$T d   # exit 1: none\n\
                  ```\n```toml\nx = 1\n```\n## Next\n```sh\n$T never\n```\n";
    let c = tour_commands(readme);
    assert_eq!(c.len(), 2, "{c:?}");
    assert_eq!(c[0].text, "$T a --b 1 --c 2");
    assert_eq!((c[0].exit_code, c[1].exit_code), (0, 1));
    assert_eq!(c[1].text, "$T d");
    assert_eq!(c[0].line, 9);
}

/// A temporary folder that sees the repository's shipped files as from the repository root.
fn tour_folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for shipped in ["scenes", "data", "problems"] {
        let target = Path::new(REPO).join(shipped);
        if target.exists() {
            std::os::unix::fs::symlink(target.canonicalize().unwrap(), dir.path().join(shipped))
                .unwrap();
        }
    }
    dir
}

#[cfg(unix)]
#[test]
fn the_readme_tour_runs_as_written() {
    let readme = std::fs::read_to_string(Path::new(REPO).join("README.md")).unwrap();
    let commands = tour_commands(&readme);
    assert!(
        commands.len() >= 10,
        "the tour has {} commands",
        commands.len()
    );
    let dir = tour_folder();
    // The reference folder, where the other tests look for it: TCPROMP_SHARED, else ../shared.
    let shared: PathBuf = std::env::var_os("TCPROMP_SHARED")
        .map_or_else(|| Path::new(REPO).join("../shared"), PathBuf::from);
    let mut ran = 0;
    for c in &commands {
        let mut text = c.text.clone();
        if text.contains("../shared/") {
            if !shared.is_dir() {
                eprintln!(
                    "README:{}: skipped (no ../shared reference folder): {text}",
                    c.line
                );
                continue;
            }
            let abs = format!("{}/", shared.canonicalize().unwrap().display());
            text = text.replace("../shared/", &abs);
        }
        if text.starts_with("$T experiment ") {
            text.push_str(" --quick");
        }
        let out = Command::new("sh")
            .arg("-c")
            .arg(&text)
            .current_dir(dir.path())
            .env("T", env!("CARGO_BIN_EXE_tcpromp"))
            .output()
            .expect("sh runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(c.exit_code),
            "README:{}: `{}` ended with {:?}, the README says {}\nstdout:\n{}\nstderr:\n{stderr}",
            c.line,
            c.text,
            out.status.code(),
            c.exit_code,
            String::from_utf8_lossy(&out.stdout)
        );
        assert!(!stderr.contains("panicked"), "README:{}: {stderr}", c.line);
        ran += 1;
    }
    assert!(ran >= 10, "only {ran} tour commands ran");
    // The tour writes into its output folder only, never beside the shipped files.
    let mut top: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    top.sort();
    assert_eq!(top, ["data", "problems", "scenes", "tour"], "{top:?}");
    // `.ci/run` checks the report of the tour's `experiment paper --quick` (the same run it would
    // otherwise repeat in release): with TCPROMP_TOUR_OUT set, the tour's `tour/out` is copied there.
    if let Some(keep) = std::env::var_os("TCPROMP_TOUR_OUT") {
        copy_dir(&dir.path().join("tour/out"), Path::new(&keep));
    }
}

/// Copies the folder `from` into `to` (created), recursively.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap_or_else(|e| panic!("{}: {e}", to.display()));
    for e in std::fs::read_dir(from).unwrap_or_else(|e| panic!("{}: {e}", from.display())) {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap_or_else(|err| {
                panic!("{} -> {}: {err}", e.path().display(), target.display())
            });
        }
    }
}
