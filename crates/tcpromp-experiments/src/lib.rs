//! The paper's experiments: scenes, the Table 2–5 runners, figures and the report.
//!
//! Each experiment writes its results under one output folder (JSON, CSV, SVG), atomically.
#![warn(missing_docs)]

use std::path::PathBuf;

pub mod adapt;
mod error;
pub mod plot;
pub mod problems;
pub mod report;
pub mod scenarios;
pub mod table2;
pub mod table3;
pub mod table4;
pub mod table5;
pub mod taskspace;

pub use error::{Error, Result};

/// Names accepted by [`run`].
pub const EXPERIMENTS: &[&str] = &[
    "paper",
    "table2",
    "table3",
    "table4",
    "table5",
    "adapt",
    "taskspace",
];

/// Options shared by every experiment.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    /// Output folder (created when missing).
    pub out_dir: PathBuf,
    /// A fast, smaller version (fewer configurations) for smoke tests.
    pub quick: bool,
    /// Seed of every random choice in the experiment.
    pub seed: u64,
    /// Configurations per scenario of Table 4 (`None`: the paper's 30, or 1 with `quick`).
    pub configurations: Option<usize>,
    /// Configurations per scenario on which Table 4 also runs ref. \[22\] (`None`: the table's
    /// default; at most `configurations`).
    pub cpromp_configurations: Option<usize>,
}

impl ExperimentOptions {
    /// The paper's sizes (`quick` off, no overrides), writing into `out_dir`, seeded by `seed`.
    pub fn new(out_dir: impl Into<PathBuf>, seed: u64) -> Self {
        ExperimentOptions {
            out_dir: out_dir.into(),
            quick: false,
            seed,
            configurations: None,
            cpromp_configurations: None,
        }
    }

    /// [`ExperimentOptions::new`] with `quick` on.
    pub fn quick(out_dir: impl Into<PathBuf>, seed: u64) -> Self {
        ExperimentOptions {
            quick: true,
            ..Self::new(out_dir, seed)
        }
    }
}

/// The files an experiment writes into its output folder, each atomically, in order.
#[derive(Debug)]
pub struct Outputs {
    dir: PathBuf,
    files: Vec<PathBuf>,
}

impl Outputs {
    /// Files to be written into `dir`.
    pub fn new(dir: &std::path::Path) -> Self {
        Outputs {
            dir: dir.to_path_buf(),
            files: Vec::new(),
        }
    }

    /// Writes `text` to `dir/name` atomically and records the file.
    ///
    /// # Errors
    /// The write's I/O error, naming the file.
    pub fn write(&mut self, name: &str, text: String) -> Result<()> {
        let path = self.dir.join(name);
        tcpromp::io::write_atomic(&path, text.as_bytes())?;
        self.files.push(path);
        Ok(())
    }

    /// Writes `value` as pretty JSON (and a final newline) to `dir/name`, as [`Outputs::write`].
    ///
    /// # Errors
    /// A value JSON cannot hold, naming the file; the write's I/O error.
    pub fn write_json<T: serde::Serialize>(&mut self, name: &str, value: &T) -> Result<()> {
        let text = serde_json::to_string_pretty(value)
            .map_err(|e| tcpromp::Error::invalid(name, e.to_string()))?;
        self.write(name, text + "\n")
    }

    /// The files written so far, in order.
    pub fn into_files(self) -> Vec<PathBuf> {
        self.files
    }
}

/// What an experiment wrote, for the CLI to print.
#[derive(Debug, Clone, Default)]
pub struct ExperimentSummary {
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// A short human-readable summary (a table in text form).
    pub text: String,
}

/// Runs the experiment called `name`.
///
/// # Errors
/// [`Error::UnknownExperiment`] for an unknown name; otherwise whatever the experiment reports.
pub fn run(name: &str, opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| tcpromp::Error::Io {
        path: opts.out_dir.clone(),
        source,
    })?;
    match name {
        "paper" => report::run(opts),
        "table2" => table2::run(opts),
        "table3" => table3::run(opts),
        "table4" => table4::run(opts),
        "table5" => table5::run(opts),
        "adapt" => adapt::run(opts),
        "taskspace" => taskspace::run(opts),
        other => Err(Error::UnknownExperiment {
            name: other.to_string(),
        }),
    }
}

/// As [`run`], reporting progress to `observer` where the experiment does (Table 4: one report
/// per finished problem); the others run as [`run`].
///
/// # Errors
/// As [`run`].
pub fn run_observed(
    name: &str,
    opts: &ExperimentOptions,
    observer: &mut dyn tcpromp::progress::Observe,
) -> Result<ExperimentSummary> {
    if name == "table4" {
        std::fs::create_dir_all(&opts.out_dir).map_err(|source| tcpromp::Error::Io {
            path: opts.out_dir.clone(),
            source,
        })?;
        return table4::run_observed(opts, observer);
    }
    run(name, opts)
}
