//! `tcpromp experiment NAME --out DIR [--quick] [--seed S]`.

use crate::Outcome;
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `tcpromp experiment`.
#[derive(clap::Args)]
pub struct Args {
    /// Which experiment: table2 (similarity vs DMP), table3 (smoothness vs VMP), table4
    /// (Algorithm 1 vs constrained ProMPs of ref. [22]), table5 (Algorithm 2 vs STOMP and
    /// RRT-Connect, Figure 7), adapt (Algorithm 2 on the paper's scenes and the varied
    /// configurations, §4.1–4.2, Figure 5), taskspace (generated 2-D instances of ref. [22]'s
    /// obstacle environment, Algorithm 1 vs ref. [22] default and official), or paper (all of
    /// them and OUT/report.html).
    pub name: String,
    /// Output folder for JSON, CSV and SVG files (created when missing; an existing file of that
    /// name is refused).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// A fast, smaller version for smoke tests.
    #[arg(long)]
    pub quick: bool,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Tables 4, 5 and adapt: configurations per scenario (default: the paper's 30; fewer with
    /// --quick); taskspace: instances (default 30; 3 with --quick).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub configurations: Option<u64>,
    /// Table 4 only: on how many of the configurations ref. [22] also runs (default: all, as
    /// the paper; at its default budget it takes 17–36 s of CPU per problem, so 10 makes the
    /// full Table 4 a 25-minute run instead of about 70).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1000))]
    pub cpromp_configurations: Option<u64>,
}

/// Runs one experiment and prints its summary.
pub fn run(args: &Args) -> anyhow::Result<Outcome> {
    let opts = tcpromp_experiments::ExperimentOptions {
        out_dir: args.out.clone(),
        quick: args.quick,
        seed: args.seed,
        configurations: args.configurations.map(|c| c as usize),
        cpromp_configurations: args.cpromp_configurations.map(|c| c as usize),
    };
    if !tcpromp_experiments::EXPERIMENTS.contains(&args.name.as_str()) {
        anyhow::bail!(
            "experiment {:?}: unknown; choose one of {}",
            args.name,
            tcpromp_experiments::EXPERIMENTS.join(", ")
        );
    }
    super::common::check_output_dir("--out", &args.out)?;
    let existed = args.out.exists();
    // Experiments that report progress (Table 4) get a bar on stderr when it is a terminal.
    let mut bar: Option<super::progress::Bar> = None;
    let mut observer = |p: &tcpromp::progress::Progress<'_>| {
        bar.get_or_insert_with(|| super::progress::Bar::new(false, p.total, p.stage))
            .set(p.done, p.stage);
    };
    let summary = tcpromp_experiments::run_observed(&args.name, &opts, &mut observer);
    drop(bar);
    let summary = summary.inspect_err(|_| {
        // Leave no trace of a failed run: remove the output folder if this run created it and
        // nothing is in it (remove_dir refuses a folder that is not empty).
        if !existed {
            let _ = std::fs::remove_dir(&args.out);
        }
    });
    let summary = summary.with_context(|| format!("experiment {}", args.name))?;
    outln!("{}", summary.text);
    for f in &summary.files {
        outln!("wrote {}", f.display());
    }
    Ok(Outcome::Success)
}
