//! `tcpromp optimize`: Algorithm 1 on a ProMP in a scene, or either method on a task-space problem.
//!
//! `tcpromp optimize --promp FILE --scene FILE --out FILE [--json] [--report FILE]` optimises a
//! joint-space ProMP under the scene's chance constraints and writes the optimised ProMP (same
//! format as `tcpromp encode`); the report (feature steps, per-step status, time) goes to
//! `--report` and, with `--json`, to stdout.
//!
//! `tcpromp optimize --problem FILE.json [--method ours|cpromp] --out FILE.json` reads a
//! task-space problem (identity kinematics, see `tcpromp::optimize::task_space`), optimises it
//! and writes the optimised weight distribution with its KL, Monte-Carlo violation rate, time and
//! per-step report. Exit code 1 when the method cannot meet every constraint.

use crate::Outcome;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use tcpromp::constraints::TaskConstraints;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::refit::RefitOptions;
use tcpromp::optimize::robot::optimize_promp;
use tcpromp::optimize::task_space::{MomentSet, TaskSpaceProblem};
use tcpromp::promp::ProMp;
use tcpromp::scene::Scene;
use tcpromp_baselines::cpromp::{self, CpOptions};

/// Which optimiser to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Method {
    /// Algorithm 1 of the paper: per feature step, then the refit.
    Ours,
    /// Constrained ProMPs of the paper's ref. [22] (Frank et al. 2021).
    Cpromp,
}

/// Arguments of `tcpromp optimize`.
#[derive(clap::Args)]
pub struct Args {
    /// Task-space problem (JSON: n_dims, basis, w_mean, w_cov, repellers, walls, waypoints,
    /// violation_probability_max).
    #[arg(long, value_name = "FILE.json", required_unless_present = "promp")]
    pub problem: Option<PathBuf>,
    /// Joint-space ProMP (JSON from `tcpromp encode`); needs --scene.
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with = "problem",
        requires = "scene"
    )]
    pub promp: Option<PathBuf>,
    /// Scene (TOML) whose walls, obstacles and start/end become the chance constraints.
    #[arg(long, value_name = "FILE", requires = "promp")]
    pub scene: Option<PathBuf>,
    /// Required clearance of the repellers (m) for --promp.
    #[arg(long, default_value_t = 0.0)]
    pub margin: f64,
    /// Write the --promp report (JSON) here.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Print the --promp report as JSON instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// The optimiser (--problem only; --promp always runs ours).
    #[arg(long, value_enum, default_value = "ours")]
    pub method: Method,
    /// Output file (JSON), written atomically.
    #[arg(long, value_name = "FILE.json")]
    pub out: PathBuf,
    /// Number of trajectories sampled for the Monte-Carlo violation rate.
    #[arg(long, default_value_t = 100_000)]
    pub samples: usize,
    /// Seed of the Monte-Carlo sampler.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Optimise the feature steps one after another (default: in parallel).
    #[arg(long)]
    pub sequential: bool,
    /// --problem: constraint estimate of Algorithm 1: tangent half-spaces on a side chosen once
    /// per obstacle (default), the paper's 2^D corners, or the 2D+1 sigma points.
    #[arg(long, value_enum)]
    pub moment_set: Option<MomentSetArg>,
    /// --problem with --method ours: bound on the passes of feature-step re-detection on the
    /// refitted ProMP (0: the paper's single pass; default 60, stopping when no step violates).
    #[arg(long)]
    pub redetect_rounds: Option<usize>,
    /// --problem: the paper's Algorithm 1 read literally (corner set, one pass, the robot's
    /// refit settings); --moment-set and --redetect-rounds still apply on top.
    #[arg(long)]
    pub paper: bool,
    /// --problem: no joint-range constraint μ⁰ ± 2σ⁰ (for either method; for --method cpromp
    /// this is the official ref. [22] setting).
    #[arg(long)]
    pub no_range: bool,
}

/// The moment-matching point set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MomentSetArg {
    /// All 2^D corners μ ± 2σ (paper Eq. (3)).
    Corners,
    /// μ and μ ± 2σ_k e_k.
    SigmaPoints,
    /// Exact moments of walls and waypoints, a tangent half-space per obstacle on a side chosen
    /// once per obstacle (a lower bound of the probability).
    Tangent,
}

/// Runs `tcpromp optimize`.
pub fn run(args: &Args) -> Result<Outcome> {
    if let (Some(promp), Some(scene)) = (&args.promp, &args.scene) {
        return run_promp(args, promp, scene);
    }
    let Some(path) = &args.problem else {
        bail!("give --promp FILE --scene FILE, or --problem FILE.json");
    };
    if args.samples == 0 {
        bail!("--samples must be at least 1");
    }
    let text = tcpromp::io::read_text(path)?;
    let mut problem = TaskSpaceProblem::parse(&text, &path.display().to_string())?;
    if args.paper {
        problem.use_paper_reading();
    }
    if args.no_range {
        problem.range_constraints = false;
    }
    if let Some(m) = args.moment_set {
        problem.moment_set = match m {
            MomentSetArg::Corners => MomentSet::Corners,
            MomentSetArg::SigmaPoints => MomentSet::SigmaPoints,
            MomentSetArg::Tangent => MomentSet::Tangent,
        };
    }
    if let Some(r) = args.redetect_rounds {
        problem.redetect_rounds = r;
    }
    let report = match args.method {
        Method::Ours => {
            let opts = Algorithm1Options {
                sequential: args.sequential,
                ..Algorithm1Options::default()
            };
            problem.run_ours(&opts, args.samples, args.seed)?
        }
        Method::Cpromp => {
            cpromp::task_space::run(&problem, &CpOptions::default(), args.samples, args.seed)?
        }
    };
    let json = serde_json::to_string_pretty(&report).context("serialising the report")?;
    tcpromp::io::write_atomic(&args.out, json.as_bytes())?;
    println!(
        "{} on {}: kl {:.4}, violation rate {:.2e} (largest per step {:.2e}, {} samples), time {:.4} s, {} parameters, min corner margin {:+.2e} -> {}",
        report.method,
        path.display(),
        report.kl,
        report.violation_rate,
        report.step_violation_max,
        report.n_samples,
        report.time_s,
        report.optimized_parameters,
        report.min_corner_margin,
        args.out.display()
    );
    if report.all_feasible {
        Ok(Outcome::Success)
    } else {
        eprintln!(
            "{}: not every constraint could be met (see the per-step report in {})",
            report.method,
            args.out.display()
        );
        Ok(Outcome::NoSolution)
    }
}

/// `--promp FILE --scene FILE`: Algorithm 1 on a joint-space ProMP.
fn run_promp(args: &Args, promp_path: &Path, scene_path: &Path) -> Result<Outcome> {
    if !args.margin.is_finite() {
        bail!("--margin must be finite");
    }
    let promp = ProMp::load(promp_path)?;
    let scene = Scene::load(scene_path)?;
    let task = TaskConstraints::from_scene(&scene, promp.n_steps(), args.margin)
        .with_context(|| format!("{}: building the constraints", scene_path.display()))?;
    if task.chain.n_dofs() != promp.n_dofs() {
        bail!(
            "{} has {} joints but the scene's robot has {}",
            promp_path.display(),
            promp.n_dofs(),
            task.chain.n_dofs()
        );
    }
    let opts = Algorithm1Options {
        sequential: args.sequential,
        ..Algorithm1Options::default()
    };
    let result = optimize_promp(&promp, &task, &opts, &RefitOptions::default())?;
    result.promp.save(&args.out)?;
    let report =
        serde_json::to_string_pretty(&result.report()).context("serialising the report")?;
    if let Some(p) = &args.report {
        tcpromp::io::write_atomic(p, report.as_bytes())?;
    }
    if args.json {
        println!("{report}");
    } else {
        println!(
            "{} feature steps of {}; time {:.4} s (optimisation 1: {:.4} s); range kept {:.1} %; \
             refit residuals: mean {:.2e} rad, sigma {:.2e} rad; {} parameters (paper's count) -> {}",
            result.marginals.feature_steps.len(),
            promp.n_steps(),
            result.time_s,
            result.time_optimization1_s,
            100.0 * result.range_kept,
            result.refit.mean_residual_max,
            result.refit.sigma_residual_max,
            result.parameters.paper_way,
            args.out.display()
        );
        for r in &result.marginals.reports {
            let worst = r
                .probabilities
                .iter()
                .zip(&r.alpha)
                .enumerate()
                .min_by(|a, b| (a.1.0 - a.1.1).total_cmp(&(b.1.0 - b.1.1)));
            if let Some((j, (p, _))) = worst {
                println!(
                    "  step {:>3}: {:?}, {} rounds, {} L-BFGS iterations, KL {:.4}, lowest F = {:.4} ({})",
                    r.step, r.status, r.outer_iterations, r.inner_iterations, r.kl, p, r.labels[j]
                );
            }
        }
    }
    if result.marginals.all_feasible() {
        Ok(Outcome::Success)
    } else {
        eprintln!("some feature steps cannot meet their constraints (status Infeasible above)");
        Ok(Outcome::NoSolution)
    }
}
