//! `tcpromp adapt --scene FILE --out DIR [--seed S] [--plan FILE] [--executions N]`: Algorithm 2
//! from a scene to a verified joint trajectory (paper §3, `tcpromp::adapt`).
//!
//! Offline (skipped with `--plan`): segments, per mode a safe training set, Algorithm 1, bounds,
//! thresholds and excluded modes; progress on stderr. Online: `--executions` executions with the
//! seeds S, S+1, …; each is checked by the ground-truth check. Writes, atomically:
//! DIR/plan.json (the offline plan), DIR/result.json (the report), and for a successful first
//! execution DIR/trajectory.csv (`t,q1..q7`) and DIR/tool.csv (`t,x,y,z,qw,qx,qy,qz`).
//! Exit 0 when the first execution succeeded, 1 when there is no safe movement (the reason is
//! printed and in result.json), 2 for bad input.

use crate::Outcome;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use tcpromp::adapt::execute::tool_poses;
use tcpromp::adapt::result::{no_solution_json, result_json};
use tcpromp::adapt::{
    AdaptEvent, AdaptObserver, AdaptOptions, AdaptScene, Demonstrations, Executor, Plan, plan,
};
use tcpromp::demo::{DEFAULT_N_STEPS, Mode};
use tcpromp::scene::Scene;

/// Arguments of `tcpromp adapt`.
#[derive(clap::Args)]
pub struct Args {
    /// The scene file (TOML): xarm7, 1–5 obstacles (cylinders, spheres, boxes), walls, start and
    /// end tool poses.
    #[arg(long, value_name = "FILE")]
    pub scene: PathBuf,
    /// Output folder (created when missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seed of the first execution (execution i uses S + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Reuse an offline plan (plan.json of an earlier run on the same scene): online only.
    #[arg(long, value_name = "FILE")]
    pub plan: Option<PathBuf>,
    /// Executions to run (the first one's trajectory is written).
    #[arg(long, default_value_t = 1)]
    pub executions: usize,
    /// Via-point grid values per varied axis (above: n³ via-points, left/right: n²).
    #[arg(long, default_value_t = 4)]
    pub grid: usize,
    /// Folder with one demonstration CSV per mode (above.csv, left.csv, right.csv: t,x,y,z,qw,qx,qy,qz)
    /// [default: the built-in synthetic demonstrations of seed 7, as in data/demos/].
    #[arg(long, value_name = "DIR")]
    pub demos: Option<PathBuf>,
    /// Resamples per segment before an execution gives up.
    #[arg(long, default_value_t = 100)]
    pub max_resamples: usize,
    /// No progress on stderr (the bar is drawn only when stderr is a terminal; without one,
    /// one line per prepared mode is printed).
    #[arg(long)]
    pub quiet: bool,
}

/// The offline stage's progress: an indicatif bar over segments × modes with the finished modes
/// printed above it on a terminal, the same lines alone otherwise, nothing with `--quiet`.
struct Progress {
    bar: super::progress::Bar,
    quiet: bool,
}

impl Progress {
    fn new(quiet: bool) -> Self {
        Progress {
            bar: super::progress::Bar::new(quiet, 0, "offline: preparing modes"),
            quiet,
        }
    }

    fn line(&self, line: String) {
        if !self.quiet && !self.bar.println(&line) {
            eprintln!("{line}");
        }
    }
}

impl AdaptObserver for Progress {
    fn event(&self, event: &AdaptEvent<'_>) {
        match event {
            AdaptEvent::Segments { n_segments } => {
                self.bar.set_length(3 * n_segments);
                self.line(format!("offline: {n_segments} segment(s), 3 modes each"));
            }
            AdaptEvent::RetryWiderBoundaries {
                segments_without_mode,
            } => {
                self.bar.set(0, "offline, second attempt");
                self.line(format!(
                    "offline: {segments_without_mode} segment(s) with every mode excluded; \
                     boundary configurations made again preferring obstacle clearance"
                ));
            }
            AdaptEvent::ModeDone { segment, mode } => {
                self.bar.inc();
                self.line(match &mode.excluded {
                Some(reason) => format!("  segment {segment} excluded {reason}"),
                None => format!(
                    "  segment {segment} {:<5}: {} of {} training trajectories{}, {} feature steps, threshold {}{} ({:.2} s)",
                    mode.mode.name(),
                    mode.training.kept,
                    mode.training.grid,
                    if mode.grid_scale > 1.0 {
                        format!(" (grid ranges ×{})", mode.grid_scale)
                    } else {
                        String::new()
                    },
                    mode.feature_steps.len(),
                    mode.threshold,
                    if mode.separable {
                        ""
                    } else {
                        " (not separable on the grid)"
                    },
                    mode.offline_s
                ),
                });
            }
        }
    }
}

fn demonstrations(dir: Option<&Path>) -> Result<Demonstrations> {
    let Some(dir) = dir else {
        return Ok(Demonstrations::synthetic(7, DEFAULT_N_STEPS)?);
    };
    let one = |m: Mode| -> Result<_> {
        let path = dir.join(format!("{}.csv", m.name()));
        let raw = tcpromp::demo::load_csv(&path)?;
        tcpromp::demo::prepare(&raw, DEFAULT_N_STEPS)
            .with_context(|| format!("--demos {}", path.display()))
    };
    Ok(Demonstrations {
        above: one(Mode::Above)?,
        left: one(Mode::Left)?,
        right: one(Mode::Right)?,
    })
}

fn write(path: &Path, text: &str) -> Result<()> {
    Ok(tcpromp::io::write_atomic(path, text.as_bytes())?)
}

/// Runs `tcpromp adapt`.
pub fn run(args: &Args) -> Result<Outcome> {
    if args.executions == 0 {
        bail!("--executions must be at least 1");
    }
    if args.grid < 2 {
        bail!("--grid must be at least 2");
    }
    let scene = Scene::load(&args.scene)?;
    let scene = AdaptScene::from_scene(&scene)
        .with_context(|| format!("--scene {}", args.scene.display()))?;
    if args.out.exists() && !args.out.is_dir() {
        bail!("--out {}: is a file; give a folder", args.out.display());
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("--out {}: cannot create the folder", args.out.display()))?;
    let (plan_path, result_path) = (args.out.join("plan.json"), args.out.join("result.json"));
    let (traj_path, tool_path) = (args.out.join("trajectory.csv"), args.out.join("tool.csv"));
    // Never leave a trajectory of an earlier run beside a failed result.
    for p in [&traj_path, &tool_path] {
        if p.is_file() {
            std::fs::remove_file(p).with_context(|| format!("cannot remove {}", p.display()))?;
        }
    }
    let (the_plan, reused) = match &args.plan {
        Some(path) => {
            let text = tcpromp::io::read_text(path)?;
            let source = path.display().to_string();
            let p = Plan::from_json_str(&text, &source)?;
            p.check_scene(&scene, &source)?;
            if !args.quiet {
                eprintln!("offline: reusing {source}");
            }
            (p, true)
        }
        None => {
            let demos = demonstrations(args.demos.as_deref())?;
            let opts = AdaptOptions {
                grid_per_axis: args.grid,
                max_resamples: args.max_resamples,
                ..AdaptOptions::default()
            };
            let progress = Progress::new(args.quiet);
            let made = plan(&scene, &demos, &opts, &progress);
            progress.bar.finish();
            match made {
                Ok(p) => (p, false),
                Err(tcpromp::Error::NoSolution(reason)) => {
                    let result = no_solution_json(&args.scene.display().to_string(), &reason);
                    write(&result_path, &serde_json::to_string_pretty(&result)?)?;
                    eprintln!("no safe movement: {reason}");
                    eprintln!("report: {}", result_path.display());
                    return Ok(Outcome::NoSolution);
                }
                Err(e) => return Err(e.into()),
            }
        }
    };
    let mut the_plan = the_plan;
    if !reused {
        the_plan.max_resamples = args.max_resamples;
    }
    write(&plan_path, &the_plan.to_json()?)?;
    let mut executor = Executor::new(&scene, &the_plan)?;
    executor.max_resamples = args.max_resamples;
    let all = (0..args.executions)
        .map(|i| executor.execute(args.seed + i as u64))
        .collect::<tcpromp::Result<Vec<_>>>()?;
    let first = &all[0];
    let result = result_json(
        &args.scene.display().to_string(),
        args.seed,
        &the_plan,
        reused,
        first,
        &all,
    );
    if first.success {
        let trajectory = first
            .trajectory
            .as_ref()
            .context("a successful execution has a trajectory")?;
        trajectory.save(&traj_path)?;
        let mut tool = String::from("t,x,y,z,qw,qx,qy,qz\n");
        for (t, pose) in trajectory
            .times
            .iter()
            .zip(tool_poses(&scene.chain, trajectory)?)
        {
            let (p, q) = (pose.translation.vector, pose.rotation);
            tool.push_str(&format!(
                "{t},{},{},{},{},{},{},{}\n",
                p.x, p.y, p.z, q.w, q.i, q.j, q.k
            ));
        }
        write(&tool_path, &tool)?;
    }
    write(&result_path, &serde_json::to_string_pretty(&result)?)?;
    let successes = all.iter().filter(|e| e.success).count();
    for (i, e) in first.segments.iter().enumerate() {
        if let Some(m) = e.mode {
            outln!(
                "segment {i}: {} (success number {} of {} feature steps, threshold {}, {} resample(s))",
                m.name(),
                e.success_number.unwrap_or(0),
                e.feature_steps,
                e.threshold.unwrap_or(0),
                e.resamples
            );
        }
    }
    if args.executions > 1 {
        outln!("{successes} of {} executions succeeded", args.executions);
    }
    outln!("plan:   {}", plan_path.display());
    outln!("report: {}", result_path.display());
    if first.success {
        outln!(
            "trajectory: {} (tool poses: {}); checked clear, min clearance {:.4} m",
            traj_path.display(),
            tool_path.display(),
            first.min_clearance_m.unwrap_or(f64::NAN)
        );
        Ok(Outcome::Success)
    } else {
        eprintln!(
            "no safe movement: {}",
            first.reason.as_deref().unwrap_or("(no reason recorded)")
        );
        Ok(Outcome::NoSolution)
    }
}
