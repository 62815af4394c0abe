//! ARCHITECTURE.md names only what exists: every backticked file path is a file or folder of
//! the workspace, and every backticked Rust item (`Type`, `module::item`, `Type::member`) is
//! defined in its sources. A rename or a move that forgets the page fails here.
//!
//! | rule | what counts |
//! |---|---|
//! | path | a token with `/` (no spaces): some workspace file or folder ends with it |
//! | item path | `a::b::c`: every segment but the last is a defined name, the last a word of the sources |
//! | type | a single CamelCase token: a defined struct, enum, trait, type or variant-like word |
//!
//! Tokens with spaces, operators or quotes (formulas, commands, JSON) are not names and are
//! skipped; the few outside names the page mentions (Python's, pyo3's) are listed below.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

/// Names from outside the workspace that the page mentions on purpose.
const EXTERNAL: &[&str] = &[
    "trajectory_msgs/JointTrajectory",
    "OSError",
    "FileNotFoundError",
    "ValueError",
    "RuntimeError",
    "Python::detach",
    "../shared/STYLE.md",
    // Build output, not in the tree.
    "target/",
];

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every file and folder below `dir`, as paths relative to the root, skipping build output.
fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name == ".git" || name == "target" || name == "node_modules" {
            continue;
        }
        let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
        if p.is_dir() {
            out.push(format!("{rel}/"));
            walk(root, &p, out);
        } else {
            out.push(rel);
        }
    }
}

/// The backticked tokens of a Markdown text; inside a fenced block (the folder tree), the
/// first word of each line, indented lines relative to the last unindented one.
fn backticked(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    let mut parent = String::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            let Some(word) = line.split_whitespace().next() else {
                continue;
            };
            if line.starts_with(' ') {
                out.push(format!("{parent}{word}"));
            } else {
                parent = word.to_string();
                out.push(parent.clone());
            }
            continue;
        }
        let mut parts = line.split('`');
        parts.next();
        while let (Some(inside), Some(_)) = (parts.next(), parts.next()) {
            out.push(inside.to_string());
        }
    }
    out
}

/// Names defined in the Rust sources (items, modules, enum variants) and every word they hold.
fn definitions(files: &[String], root: &Path) -> (BTreeSet<String>, BTreeSet<String>) {
    const KEYWORDS: &[&str] = &[
        "struct", "enum", "trait", "type", "fn", "mod", "const", "static",
    ];
    let mut defined: BTreeSet<String> = [
        "tcpromp",
        "tcpromp_baselines",
        "tcpromp_experiments",
        "tcpromp_cli",
    ]
    .map(String::from)
    .into();
    let mut words = BTreeSet::new();
    for f in files.iter().filter(|f| f.ends_with(".rs")) {
        let text = fs::read_to_string(root.join(f)).unwrap_or_default();
        let tokens: Vec<&str> = text
            .split(|c: char| !(c.is_alphanumeric() || c == '_'))
            .filter(|t| !t.is_empty())
            .collect();
        for w in tokens.windows(2) {
            if KEYWORDS.contains(&w[0]) {
                defined.insert(w[1].to_string());
            }
        }
        // Enum variants and `pub use` re-exports: a capitalised word first on its line.
        for line in text.lines() {
            let t = line.trim_start();
            let first: String = t
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if first.chars().next().is_some_and(char::is_uppercase) {
                defined.insert(first);
            }
        }
        words.extend(tokens.iter().map(|t| t.to_string()));
    }
    (defined, words)
}

fn is_ident(s: &str) -> bool {
    !s.is_empty()
        && s.chars().all(|c| c.is_alphanumeric() || c == '_')
        && !s.starts_with(|c: char| c.is_ascii_digit())
}

/// What the page names that does not exist, and how many names it checked.
fn missing_names(
    text: &str,
    files: &[String],
    defined: &BTreeSet<String>,
    words: &BTreeSet<String>,
) -> (Vec<String>, usize) {
    let mut missing = Vec::new();
    let mut checked = 0;
    for raw in backticked(text) {
        let tok = raw.trim().trim_end_matches("()");
        if EXTERNAL.contains(&tok) || tok.contains(' ') {
            continue;
        }
        if tok.contains('/') && !tok.contains("::") {
            let ok = tok
                .chars()
                .all(|c| c.is_alphanumeric() || "_-./".contains(c));
            if !ok {
                continue;
            }
            checked += 1;
            let t = tok.trim_start_matches("./");
            let found = files.iter().any(|f| {
                f == t
                    || f.ends_with(&format!("/{t}"))
                    || f.trim_end_matches('/') == t
                    || f.trim_end_matches('/')
                        .ends_with(&format!("/{}", t.trim_end_matches('/')))
            });
            if !found {
                missing.push(format!("path `{tok}`"));
            }
        } else if tok.contains("::") {
            let segs: Vec<&str> = tok.split("::").collect();
            if !segs.iter().all(|s| is_ident(s)) {
                continue;
            }
            checked += 1;
            let (last, init) = segs.split_last().unwrap();
            if let Some(s) = init.iter().find(|s| !defined.contains(**s)) {
                missing.push(format!("`{s}` of `{tok}`"));
            } else if !words.contains(*last) {
                missing.push(format!("`{last}` of `{tok}`"));
            }
        } else if tok.ends_with(".rs") && is_ident(tok.trim_end_matches(".rs")) {
            checked += 1;
            if !files.iter().any(|f| f.ends_with(&format!("/{tok}"))) {
                missing.push(format!("file `{tok}`"));
            }
        } else if is_ident(tok)
            && tok.starts_with(|c: char| c.is_ascii_uppercase())
            && tok.chars().any(|c| c.is_ascii_lowercase())
        {
            checked += 1;
            if !defined.contains(tok) {
                missing.push(format!("item `{tok}`"));
            }
        }
    }
    (missing, checked)
}

#[test]
fn every_path_and_item_architecture_md_names_exists() {
    let root = workspace_root();
    let text = fs::read_to_string(root.join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let mut files = Vec::new();
    walk(&root, &root, &mut files);
    assert!(
        files.iter().any(|f| f == "crates/tcpromp/src/lib.rs"),
        "the walk found the workspace"
    );
    let (defined, words) = definitions(&files, &root);
    // The check itself can fail: names made up at run time (so no source holds them) are
    // reported, real ones are not.
    let fake = ["Gone", "Since", "Long"].concat();
    let probe = format!(
        "`{fake}` `optimize::{fake}` `ProMp::{fake}` `src/{fake}.rs` `{fake}.rs` `ProMp` `optimize/robot.rs`"
    );
    let (probe_missing, probe_checked) = missing_names(&probe, &files, &defined, &words);
    assert_eq!(probe_checked, 7);
    assert_eq!(probe_missing.len(), 5, "{probe_missing:?}");
    let (missing, checked) = missing_names(&text, &files, &defined, &words);
    assert!(checked > 100, "only {checked} names were checked");
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names what does not exist:\n{}",
        missing.join("\n")
    );
}
