//! `tcpromp constraints`: the feature steps of a ProMP in a scene — the steps and constraints whose
//! moment-matched probability is below α — with a Monte-Carlo estimate beside each.

use crate::Outcome;
use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use tcpromp::constraints::task::DEFAULT_MONTE_CARLO_SAMPLES;
use tcpromp::constraints::{
    JointRangeMode, MomentSet, TaskConstraints, evaluate_steps, monte_carlo_reports,
};
use tcpromp::promp::ProMp;
use tcpromp::scene::Scene;

/// The most Monte-Carlo samples per step: 10⁶ estimate a probability to ±0.001 (95 %) and take
/// seconds per step; more only makes the command slow.
pub const MAX_MONTE_CARLO_SAMPLES: usize = 1_000_000;

/// Arguments of `tcpromp constraints`.
#[derive(clap::Args)]
pub struct Args {
    /// The ProMP (JSON from `tcpromp encode`).
    #[arg(long)]
    pub promp: PathBuf,
    /// The scene (TOML).
    #[arg(long)]
    pub scene: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Report every constraint of every step, not only the violated ones.
    #[arg(long)]
    pub all: bool,
    /// Required confidence α.
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.95)]
    pub alpha: f64,
    /// Moment-matching set: `corners` (2^D, the paper's) or `sigma-points` (2D+1 sigma points;
    /// `sigma` is accepted too), the spelling of `optimize --moment-set`.
    #[arg(long, default_value = "corners")]
    pub moment_set: String,
    /// Joint ranges: `learned` (μ⁰ ∓ 2σ⁰ ∩ hardware limits, the paper's) or `hardware`.
    #[arg(long, default_value = "learned")]
    pub joint_ranges: String,
    /// Required clearance of the repellers (m).
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.0)]
    pub margin: f64,
    /// Monte-Carlo samples per reported step (0 = no Monte-Carlo check).
    #[arg(long, default_value_t = DEFAULT_MONTE_CARLO_SAMPLES)]
    pub monte_carlo: usize,
    /// Seed of the Monte-Carlo samples.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// No progress bar (it is drawn on stderr only when stderr is a terminal).
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `tcpromp constraints`.
pub fn run(args: &Args) -> Result<Outcome> {
    if !(args.alpha > 0.0 && args.alpha < 1.0) {
        bail!("--alpha {} must be in (0, 1)", args.alpha);
    }
    if !(args.margin.is_finite() && args.margin >= 0.0) {
        bail!("--margin {} must be a finite number ≥ 0 (m)", args.margin);
    }
    let (set, moment_set) = match args.moment_set.as_str() {
        "corners" => (MomentSet::Corners, "corners"),
        "sigma-points" | "sigma" => (
            MomentSet::SigmaPoints {
                kappa: tcpromp::constraints::moment::DEFAULT_SIGMA_POINT_KAPPA,
            },
            "sigma-points",
        ),
        other => bail!("--moment-set {other:?}: use corners or sigma-points"),
    };
    if args.monte_carlo > MAX_MONTE_CARLO_SAMPLES {
        bail!(
            "--monte-carlo {}: at most {MAX_MONTE_CARLO_SAMPLES} samples per step (the default \
             {DEFAULT_MONTE_CARLO_SAMPLES} estimates a probability to about ±0.002)",
            args.monte_carlo
        );
    }
    let joint_range_mode = match args.joint_ranges.as_str() {
        "learned" => JointRangeMode::Learned,
        "hardware" => JointRangeMode::HardwareOnly,
        other => bail!("--joint-ranges {other:?}: use learned or hardware"),
    };
    let promp = ProMp::load(&args.promp)?;
    let scene = Scene::load(&args.scene)?;
    let mut task = TaskConstraints::from_scene(&scene, promp.n_steps(), args.margin)
        .with_context(|| format!("{}: building the constraints", args.scene.display()))?;
    if task.chain.n_dofs() != promp.n_dofs() {
        bail!(
            "{} has {} joints but the scene's robot has {}",
            args.promp.display(),
            promp.n_dofs(),
            task.chain.n_dofs()
        );
    }
    task.alpha = args.alpha;
    task.set = set;
    task.joint_range_mode = joint_range_mode;
    let marginals = promp.marginals();
    let mut reports = evaluate_steps(&task, &marginals)?;
    let n_steps = reports.len();
    if !args.all {
        reports.retain(|r| !r.violated.is_empty());
    }
    if args.monte_carlo > 0 {
        let bar = super::progress::Bar::new(args.quiet, reports.len(), "Monte-Carlo check");
        monte_carlo_reports(
            &task,
            &marginals,
            &mut reports,
            args.monte_carlo,
            args.seed,
            &mut bar.observer(),
        )?;
        bar.finish();
    }
    let features: Vec<usize> = reports
        .iter()
        .filter(|r| !r.violated.is_empty())
        .map(|r| r.step)
        .collect();
    if args.json {
        let out = serde_json::json!({
            "scene": scene.name,
            "promp": args.promp.display().to_string(),
            "n_steps": n_steps,
            "alpha": args.alpha,
            "moment_set": moment_set,
            "joint_ranges": args.joint_ranges,
            "monte_carlo_samples": args.monte_carlo,
            "feature_steps": features,
            "steps": reports,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(Outcome::Success);
    }
    println!(
        "scene {}, ProMP {} ({} steps, {} joints), α = {}, moment set {}",
        scene.name,
        args.promp.display(),
        n_steps,
        promp.n_dofs(),
        args.alpha,
        moment_set
    );
    if features.is_empty() {
        println!("no feature steps: every constraint holds with probability ≥ α at every step");
    } else {
        let list: Vec<String> = features.iter().map(|s| s.to_string()).collect();
        println!(
            "feature steps ({} of {n_steps}): {}",
            features.len(),
            list.join(", ")
        );
    }
    let mc_head = if args.monte_carlo > 0 {
        format!("Monte-Carlo ({:e} samples)", args.monte_carlo as f64)
    } else {
        String::new()
    };
    for r in &reports {
        println!("step {}", r.step);
        println!(
            "  {:<44} {:>15}  {}",
            "constraint", "moment-matched", mc_head
        );
        let shown: Vec<usize> = if args.all {
            (0..r.labels.len()).collect()
        } else {
            r.violated.clone()
        };
        for j in shown {
            let mark = if r.probabilities[j] < args.alpha {
                " <α"
            } else {
                ""
            };
            let mc = r
                .monte_carlo
                .as_ref()
                .map_or(String::new(), |m| format!("{:.4}", m[j]));
            println!(
                "  {:<44} {:>15.4}  {mc}{mark}",
                r.labels[j], r.probabilities[j]
            );
        }
    }
    Ok(Outcome::Success)
}
