//! `tcpromp encode`: learn a joint-space ProMP from joint trajectory CSVs.

use crate::Outcome;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use tcpromp::promp::{Basis, DEFAULT_N_BASIS, DEFAULT_N_STEPS, FitOptions, ProMp};
use tcpromp::trajectory::{JointTrajectory, MAX_N_STEPS};

/// The most weights D·K `encode` writes: Σ_w then has 4 million entries (32 MB in memory, about
/// 110 MB of JSON) and encoding takes about 6 s. The paper's ProMPs have 7 × 35 = 245; far larger ones
/// take minutes and gigabytes for no gain (see [`MAX_BASIS_PER_STEP`]).
pub const MAX_WEIGHTS: usize = 2_000;

/// The most basis functions per resampled step, K ≤ 2T: the fit has T equations per joint, so
/// weights beyond them are set by the ridge term alone, not by the data. The paper's K = 35 for
/// T = 30 is within.
pub const MAX_BASIS_PER_STEP: usize = 2;

/// Arguments of `tcpromp encode`.
#[derive(clap::Args)]
pub struct Args {
    /// Joint trajectory CSVs (header `t,q1,…,qD`; s, rad), or directories whose `*.csv` files
    /// are all read (sorted by name).
    #[arg(long, num_args = 1.., required = true)]
    pub trajectories: Vec<PathBuf>,
    /// Output ProMP file (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Basis functions per joint K.
    #[arg(long, default_value_t = DEFAULT_N_BASIS)]
    pub n_basis: usize,
    /// Steps T every trajectory is resampled to (uniform in its own time span).
    #[arg(long, default_value_t = DEFAULT_N_STEPS)]
    pub n_steps: usize,
    /// Ridge coefficient λ of the per-trajectory regression.
    #[arg(long, allow_hyphen_values = true, default_value_t = tcpromp::promp::model::DEFAULT_RIDGE)]
    pub ridge: f64,
    /// ε (rad²) added to the diagonal of Σ_w so that it is positive definite.
    #[arg(long, allow_hyphen_values = true, default_value_t = tcpromp::promp::model::DEFAULT_COV_REGULARIZATION)]
    pub cov_regularization: f64,
    /// No progress bar (it is drawn on stderr only when stderr is a terminal).
    #[arg(long)]
    pub quiet: bool,
}

/// The CSV files named by the arguments, directories expanded.
fn collect_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("{}: cannot list the directory", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x.eq_ignore_ascii_case("csv")))
                .collect();
            if found.is_empty() {
                bail!("{}: the directory holds no .csv files", p.display());
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

/// Runs `tcpromp encode`.
pub fn run(args: &Args) -> Result<Outcome> {
    if args.n_steps < 2 || args.n_steps > MAX_N_STEPS {
        bail!(
            "--n-steps {}: give 2 to {MAX_N_STEPS} steps (the paper uses {DEFAULT_N_STEPS})",
            args.n_steps
        );
    }
    if args.n_basis == 0 || args.n_basis > MAX_BASIS_PER_STEP * args.n_steps {
        bail!(
            "--n-basis {}: give 1 to {} basis functions for --n-steps {} (at most \
             {MAX_BASIS_PER_STEP} per step: more are not determined by the data; the paper uses \
             K = {DEFAULT_N_BASIS} for T = {DEFAULT_N_STEPS})",
            args.n_basis,
            MAX_BASIS_PER_STEP * args.n_steps,
            args.n_steps
        );
    }
    super::common::check_output("--out", &args.out)?;
    let files = collect_files(&args.trajectories)?;
    let mut resampled = Vec::with_capacity(files.len());
    let mut dof_names: Option<(Vec<String>, &Path)> = None;
    let bar = super::progress::Bar::new(args.quiet, files.len(), "reading trajectories");
    for (k, f) in files.iter().enumerate() {
        bar.set(k, "reading trajectories");
        let tr = JointTrajectory::load(f, None)?;
        let n_weights = tr.n_dofs().saturating_mul(args.n_basis);
        if n_weights > MAX_WEIGHTS {
            bail!(
                "--n-basis {}: {} joints × {} basis functions = {n_weights} weights, above the \
                 {MAX_WEIGHTS} encode supports (Σ_w would hold {n_weights}² numbers); use at most \
                 {} basis functions",
                args.n_basis,
                tr.n_dofs(),
                args.n_basis,
                MAX_WEIGHTS / tr.n_dofs().max(1)
            );
        }
        match &dof_names {
            None => dof_names = Some((tr.dof_names(), f)),
            Some((names, first)) if *names != tr.dof_names() => bail!(
                "{}: joints {:?} differ from {:?} in {}",
                f.display(),
                tr.dof_names(),
                names,
                first.display()
            ),
            Some(_) => {}
        }
        resampled.push(
            tr.resample(args.n_steps)
                .with_context(|| f.display().to_string())?,
        );
    }
    bar.finish();
    let (names, _) = dof_names.context("no trajectories given")?;
    let options = FitOptions {
        basis: Basis::new(args.n_basis, tcpromp::promp::DEFAULT_OVERLAP)?,
        ridge: args.ridge,
        cov_regularization: args.cov_regularization,
        ..FitOptions::default()
    };
    let n_weights = names.len() * args.n_basis;
    let spinner = super::progress::Bar::spinner(
        args.quiet,
        &format!("fitting the ProMP ({n_weights} weights)"),
    );
    let promp = ProMp::fit(&resampled, names, &options)?;
    spinner.message(&format!("writing {}", args.out.display()));
    promp.save(&args.out)?;
    spinner.finish();
    let m = promp.marginals();
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for s in m.sigma.iter().flatten() {
        lo = lo.min(*s);
        hi = hi.max(*s);
    }
    outln!(
        "encoded {} trajectories ({} joints, T = {}, K = {}) into {}; per-step σ from {:.3e} to {:.3e} rad",
        files.len(),
        promp.n_dofs(),
        promp.n_steps(),
        promp.n_basis(),
        args.out.display(),
        lo,
        hi
    );
    Ok(Outcome::Success)
}
