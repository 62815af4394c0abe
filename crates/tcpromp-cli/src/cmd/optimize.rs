//! `tcpromp optimize`: Algorithm 1 (or ref. [22]) on a ProMP in a scene, or either method on a
//! task-space problem; every result ends with the sampling verification.
//!
//! `tcpromp optimize --promp FILE --scene FILE --out FILE [--method ours|cpromp] [--json]
//! [--report FILE]` optimises a joint-space ProMP under the scene's chance constraints and writes
//! the optimised ProMP (same format as `tcpromp encode`); the report (feature steps, per-step
//! status, the moment-matched estimate, the verification, time) goes to `--report` and, with
//! `--json`, to stdout.
//!
//! `tcpromp optimize --problem FILE.json [--method ours|cpromp] --out FILE.json` reads a
//! task-space problem (identity kinematics, see `tcpromp::optimize::task_space`), optimises it
//! and writes the optimised weight distribution with its KL, verification, time and per-step
//! report.
//!
//! Exit code 0 only when the sampling verification passes (every constraint at every step has a
//! sampled probability ≥ α − 3 SE); 1 when it does not (the shortfalls are in the report, a short
//! line on stderr), whatever the method's own estimate says; 2 for bad input, found before any
//! optimisation (outputs included).

use crate::Outcome;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use tcpromp::constraints::TaskConstraints;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::refit::RefitOptions;
use tcpromp::optimize::robot::{default_verify_options, optimize_promp_with};
use tcpromp::optimize::task_space::{TaskMoments, TaskSpaceProblem};
use tcpromp::optimize::verify::{MIN_SAMPLES, Verification, VerifyOptions};
use tcpromp::promp::ProMp;
use tcpromp::scene::Scene;
use tcpromp_baselines::cpromp::{self, CpOptions};
use tcpromp_baselines::cpromp_robot;

use super::common::check_output;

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
    /// The optimiser (with --promp, cpromp is ref. [22] on the robot, as in Table 4).
    #[arg(long, value_enum, default_value = "ours")]
    pub method: Method,
    /// Output file (JSON), written atomically.
    #[arg(long, value_name = "FILE.json")]
    pub out: PathBuf,
    /// Trajectories sampled by the verification (every step checked on each; at least 10000)
    /// [default: 100000 for --problem, 10000 for --promp].
    #[arg(long)]
    pub samples: Option<usize>,
    /// Seed of the verification's sampler.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Optimise the feature steps one after another (default: in parallel).
    #[arg(long)]
    pub sequential: bool,
    /// --problem: constraint estimate of Algorithm 1: tangent half-spaces on a side chosen once
    /// per obstacle (default), the paper's 2^D corners, or the 2D+1 sigma points.
    #[arg(long, value_enum)]
    pub moment_set: Option<MomentSetArg>,
    /// --method ours (--problem or --promp): bound on the passes of feature-step re-detection on
    /// the refitted ProMP (0: the paper's single pass; default 60, stopping when no step violates).
    #[arg(long)]
    pub redetect_rounds: Option<usize>,
    /// --problem: the paper's Algorithm 1 read literally (corner set, one pass, the robot's
    /// refit settings); --moment-set and --redetect-rounds still apply on top.
    #[arg(long)]
    pub paper: bool,
    /// --problem: no joint-range constraint μ⁰ ± 2σ⁰ (for either method; for --method cpromp
    /// this is the official ref. [22] setting, which also takes the official code's unscented
    /// transform, `CpOptions::official_code`).
    #[arg(long)]
    pub no_range: bool,
}

/// The moment-matching point set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MomentSetArg {
    /// All 2^D corners μ ± 2σ (paper Eq. (3)).
    Corners,
    /// μ and μ ± 2σ_k e_k (equal weights; `TaskMoments::AxisPoints`).
    #[value(alias = "axis-points")]
    SigmaPoints,
    /// Exact moments of walls and waypoints, a tangent half-space per obstacle on a side chosen
    /// once per obstacle (a lower bound of the probability).
    Tangent,
}

/// The verification settings from `--samples` and `--seed`.
fn verify_options(args: &Args, default_samples: usize) -> Result<VerifyOptions> {
    let n_samples = args.samples.unwrap_or(default_samples);
    if n_samples < MIN_SAMPLES {
        bail!("--samples {n_samples}: the verification needs at least {MIN_SAMPLES} per step");
    }
    Ok(VerifyOptions {
        n_samples,
        seed: args.seed,
        ..VerifyOptions::default()
    })
}

/// Exit code from the sampling verdict; on failure one short stderr line.
fn outcome(method: &str, v: &Verification, report_in: &str) -> Outcome {
    if v.passed {
        return Outcome::Success;
    }
    eprintln!(
        "{method}: the sampling verification failed: {} (constraint, step) pairs below α − {} SE, \
         e.g. {} (all in {report_in})",
        v.shortfalls.len(),
        v.se_factor,
        v.shortfall_summary(1)
    );
    Outcome::NoSolution
}

fn verdict_line(v: &Verification) -> String {
    let worst = v.tightest.as_ref().map_or(String::new(), |t| {
        format!(
            "; tightest: step {} {} {:.5} (α {}, SE {:.1e})",
            t.step, t.constraint, t.probability, t.alpha, t.standard_error
        )
    });
    format!(
        "verification ({} samples, seed {}): {} — {} shortfalls, obstacle union violation {:.2e}{worst}",
        v.n_samples,
        v.seed,
        if v.passed { "passed" } else { "FAILED" },
        v.shortfalls.len(),
        v.obstacle_union_violation_rate
    )
}

/// Runs `tcpromp optimize`.
pub fn run(args: &Args) -> Result<Outcome> {
    // Every output is checked before any work, so a bad one fails at once (exit 2).
    check_output("--out", &args.out)?;
    if let Some(r) = &args.report {
        check_output("--report", r)?;
    }
    if let (Some(promp), Some(scene)) = (&args.promp, &args.scene) {
        return run_promp(args, promp, scene);
    }
    let Some(path) = &args.problem else {
        bail!("give --promp FILE --scene FILE, or --problem FILE.json");
    };
    let verify = verify_options(args, 100_000)?;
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
            MomentSetArg::Corners => TaskMoments::Corners,
            MomentSetArg::SigmaPoints => TaskMoments::AxisPoints,
            MomentSetArg::Tangent => TaskMoments::Tangent,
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
            problem.run_ours(&opts, verify.n_samples, verify.seed)?
        }
        Method::Cpromp => cpromp::task_space::run(
            &problem,
            &if args.no_range {
                CpOptions::official_code()
            } else {
                CpOptions::default()
            },
            verify.n_samples,
            verify.seed,
        )?,
    };
    let json = serde_json::to_string_pretty(&report).context("serialising the report")?;
    tcpromp::io::write_atomic(&args.out, json.as_bytes())?;
    outln!(
        "{} on {}: kl {:.4}, time {:.4} s, {} parameters; estimate (method's own): {}, min corner margin {:+.2e} -> {}",
        report.method,
        path.display(),
        report.kl,
        report.time_s,
        report.optimized_parameters,
        if report.estimated_all_feasible {
            "all feasible"
        } else {
            "not all feasible"
        },
        report.min_corner_margin,
        args.out.display()
    );
    outln!(
        "  {}; largest per-step obstacle share {:.2e} (step {})",
        verdict_line(&report.verification),
        report.step_violation_max,
        report.step_violation_max_step
    );
    Ok(outcome(
        &report.method,
        &report.verification,
        &args.out.display().to_string(),
    ))
}

/// `--promp FILE --scene FILE`: Algorithm 1 (or ref. [22]) on a joint-space ProMP.
/// A `--promp` run's report: written to `--report` when given, printed with `--json`. Returns
/// whether it was printed (without `--json` the caller prints its summary instead).
fn emit_report(args: &Args, report: &impl serde::Serialize) -> Result<bool> {
    let text = serde_json::to_string_pretty(report).context("serialising the report")?;
    if let Some(p) = &args.report {
        tcpromp::io::write_atomic(p, text.as_bytes())?;
    }
    if args.json {
        outln!("{text}");
    }
    Ok(args.json)
}

/// The outcome of a `--promp` run, naming where its report is.
fn promp_outcome(method: &str, args: &Args, v: &Verification) -> Outcome {
    let where_ = args.report.as_ref().map_or(
        "the report; write it with --report FILE or --json".to_string(),
        |p| p.display().to_string(),
    );
    outcome(method, v, &where_)
}

fn run_promp(args: &Args, promp_path: &Path, scene_path: &Path) -> Result<Outcome> {
    if !args.margin.is_finite() {
        bail!("--margin must be finite");
    }
    let verify = verify_options(args, default_verify_options().n_samples)?;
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
    if args.method == Method::Cpromp {
        return run_promp_cpromp(args, &promp, &task, &verify);
    }
    let mut opts = Algorithm1Options {
        sequential: args.sequential,
        ..Algorithm1Options::default()
    };
    if let Some(r) = args.redetect_rounds {
        opts.redetect.rounds = r;
    }
    let result = optimize_promp_with(&promp, &task, &opts, &RefitOptions::default(), &verify)?;
    result.promp.save(&args.out)?;
    if !emit_report(args, &result.report())? {
        outln!(
            "{} feature steps of {} in {} pass(es) ({:?}, {:?}); time {:.4} s (optimisation 1: {:.4} s, \
             refits: {:.4} s); range kept {:.1} %; \
             refit residuals: mean {:.2e} rad, sigma {:.2e} rad; {} parameters (paper's count); \
             estimate (moment matching): {} -> {}",
            result.marginals.feature_steps.len(),
            promp.n_steps(),
            result.steps_per_pass.len(),
            result.steps_per_pass,
            result.redetect_stop,
            result.time_s,
            result.time_optimization1_s,
            result.time_refit_s,
            100.0 * result.range_kept,
            result.refit.mean_residual_max,
            result.refit.sigma_residual_max,
            result.parameters.paper_way,
            if result.marginals.estimated_all_feasible() {
                "all feasible"
            } else {
                "not all feasible"
            },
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
                outln!(
                    "  step {:>3}: {:?}, {} rounds, {} L-BFGS iterations, KL {:.4}, lowest F = {:.4} ({})",
                    r.step,
                    r.status,
                    r.outer_iterations,
                    r.inner_iterations,
                    r.kl,
                    p,
                    r.labels[j]
                );
            }
        }
        outln!("  {}", verdict_line(&result.verification));
    }
    Ok(promp_outcome("ours", args, &result.verification))
}

/// The `--report` of `--promp --method cpromp`.
#[derive(serde::Serialize)]
struct CpPrompReport<'a> {
    method: &'static str,
    /// Ref. [22]'s own estimate: its unscented transform says every constraint holds.
    estimated_all_feasible: bool,
    status: cpromp::CpStatus,
    rounds: usize,
    iterations: usize,
    kl: f64,
    optimized_parameters: usize,
    time_s: f64,
    verification: &'a Verification,
}

/// `--promp --method cpromp`: ref. [22] on the robot (Table 4's adapter), then the verification.
fn run_promp_cpromp(
    args: &Args,
    promp: &ProMp,
    task: &TaskConstraints,
    verify: &VerifyOptions,
) -> Result<Outcome> {
    let run = cpromp_robot::run_verified(promp, task, &CpOptions::default(), verify)?;
    run.promp.save(&args.out)?;
    let r = CpPrompReport {
        method: "cpromp",
        estimated_all_feasible: run.result.status == cpromp::CpStatus::Feasible,
        status: run.result.status,
        rounds: run.result.rounds,
        iterations: run.result.iterations,
        kl: run.result.kl,
        optimized_parameters: run.result.optimized_parameters,
        time_s: run.time_s,
        verification: &run.verification,
    };
    if !emit_report(args, &r)? {
        outln!(
            "cpromp (ref. [22]): {:?} after {} rounds, kl {:.4}, time {:.3} s, {} parameters; \
             estimate (unscented transform): {} -> {}",
            r.status,
            r.rounds,
            r.kl,
            r.time_s,
            r.optimized_parameters,
            if r.estimated_all_feasible {
                "all feasible"
            } else {
                "not all feasible"
            },
            args.out.display()
        );
        outln!("  {}", verdict_line(&run.verification));
    }
    Ok(promp_outcome("cpromp", args, &run.verification))
}
