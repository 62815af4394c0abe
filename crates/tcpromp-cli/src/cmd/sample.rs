//! `tcpromp sample --promp FILE [--mean] [--n N] [--seed S] --out DIR`: a ProMP's mean and seeded
//! samples as joint trajectory CSVs, optionally with their ROS JointTrajectory form.

use super::common::{
    RobotArgs, TrajectoryFormat, TrajectoryOutputArgs, check_output_dir, create_output_dir,
};
use crate::Outcome;
use anyhow::{Context, Result, bail};
use rand::SeedableRng;
use std::path::PathBuf;
use tcpromp::promp::ProMp;
use tcpromp::trajectory::{JointTrajectory, MAX_N_STEPS, ensure_n_steps_bounded};

/// The most samples one call writes (one file each, or two with `--format ros-json`).
pub const MAX_SAMPLES: usize = 10_000;

/// Arguments of `tcpromp sample`.
#[derive(clap::Args)]
#[command(
    after_help = "Writes DIR/mean.csv (--mean) and DIR/sample_000.csv, ... (--n N): \
    joint trajectories t,q1,...,qN (s, rad) at uniform phase, t = phase × duration (the form \
    `encode` and `check` read), where the duration is --duration or the shortest that keeps the \
    rest-to-rest timing within the limits. With --format ros-json each CSV gets NAME.ros.json \
    beside it: the same points as a ROS trajectory_msgs/JointTrajectory, timed rest to rest within the \
    robot's URDF velocity limits and --max-acceleration (velocities and accelerations \
    included). Samples are drawn from the weight distribution N(μ_w, Σ_w) with a seeded \
    generator; the same seed gives the same files.\n\n\
    Sampling checks nothing: run `tcpromp check --scene FILE --trajectory DIR/mean.csv` for the \
    ground-truth check of a trajectory in a scene.\n\n\
    Example:\n  \
    tcpromp sample --promp promp.json --mean --n 5 --seed 3 --out samples --format ros-json"
)]
pub struct Args {
    /// The ProMP (JSON from `tcpromp encode` or `tcpromp optimize --promp`).
    #[arg(long)]
    pub promp: PathBuf,
    /// Write the mean trajectory, DIR/mean.csv.
    #[arg(long)]
    pub mean: bool,
    /// Write N sampled trajectories, DIR/sample_000.csv, ...
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub n: usize,
    /// Seed of the samples.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Steps per trajectory [default: the ProMP's T].
    #[arg(long, value_name = "T")]
    pub steps: Option<usize>,
    /// Output folder (created when missing; files of the same names in it are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    #[command(flatten)]
    pub output: TrajectoryOutputArgs,
    #[command(flatten)]
    pub robot: RobotArgs,
}

/// Runs `tcpromp sample`.
pub fn run(args: &Args) -> Result<Outcome> {
    if !args.mean && args.n == 0 {
        bail!("give --mean, --n N (N ≥ 1), or both: nothing to write");
    }
    if args.n > MAX_SAMPLES {
        bail!(
            "--n {}: at most {MAX_SAMPLES} samples per call (one file each)",
            args.n
        );
    }
    if let Some(t) = args.steps {
        if t < 2 {
            bail!("--steps {t}: a trajectory needs at least 2 steps");
        }
        ensure_n_steps_bounded("--steps", t).map_err(|_| {
            anyhow::anyhow!("--steps {t}: at most {MAX_N_STEPS} steps are supported")
        })?;
    }
    args.output.validate()?;
    check_output_dir("--out", &args.out)?;
    let chain = args.robot.load()?;
    let promp = ProMp::load(&args.promp)?;
    if promp.n_dofs() != chain.n_dofs() {
        bail!(
            "{} has {} joints but the robot {} has {}; give the robot with --robot",
            args.promp.display(),
            promp.n_dofs(),
            chain.name(),
            chain.n_dofs()
        );
    }
    let n_steps = args.steps.unwrap_or(promp.n_steps());
    let mut paths = Vec::new();
    if args.mean {
        paths.push((
            "mean".to_string(),
            promp.trajectory(promp.w_mean(), n_steps),
        ));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    for (k, q) in promp
        .sample_trajectories(args.n, n_steps, &mut rng)
        .into_iter()
        .enumerate()
    {
        paths.push((format!("sample_{k:03}"), q));
    }
    // Time everything before writing anything, so that a duration the limits refuse leaves no
    // partial folder behind.
    let mut outputs = Vec::with_capacity(paths.len());
    for (name, q) in paths {
        let csv = args.out.join(format!("{name}.csv"));
        let timed = args.output.time(&name, &q, &chain)?;
        let trajectory = uniform_csv(q, timed.duration_s)?;
        outputs.push((csv, trajectory, timed));
    }
    create_output_dir("--out", &args.out)?;
    let mut written = 0;
    let mut outside_limits = Vec::new();
    let (mut shortest, mut longest) = (f64::INFINITY, 0.0f64);
    for (csv, trajectory, timed) in &outputs {
        if let Some(step) =
            (0..trajectory.n_steps()).find(|&i| chain.check_limits(&trajectory.step(i)).is_err())
        {
            outside_limits.push(format!(
                "{} (from step {step})",
                csv.file_name().unwrap_or_default().to_string_lossy()
            ));
        }
        shortest = shortest.min(timed.duration_s);
        longest = longest.max(timed.duration_s);
        written += args
            .output
            .write(csv, trajectory, timed)
            .with_context(|| format!("writing into {}", args.out.display()))?
            .len();
    }
    let what = match (args.mean, args.n) {
        (true, 0) => "the mean".to_string(),
        (true, n) => format!("the mean and {n} samples (seed {})", args.seed),
        (false, n) => format!("{n} samples (seed {})", args.seed),
    };
    let durations = if (longest - shortest).abs() < 5e-3 {
        format!("{longest:.2} s")
    } else {
        format!("{shortest:.2} to {longest:.2} s")
    };
    let ros = match args.output.format {
        TrajectoryFormat::RosJson => ", each CSV with its ROS JointTrajectory JSON",
        TrajectoryFormat::Csv => "",
    };
    outln!(
        "wrote {written} files into {}: {what}, {n_steps} steps, {} joints{ros}; duration \
         {durations} (the rest-to-rest timing within the URDF velocity limits and {} rad/s²)",
        args.out.display(),
        promp.n_dofs(),
        args.output.max_acceleration
    );
    if outside_limits.is_empty() {
        outln!("every trajectory is within the robot's joint position limits");
    } else {
        outln!(
            "{} of {} trajectories leave the robot's joint position limits: {}",
            outside_limits.len(),
            outputs.len(),
            outside_limits.join(", ")
        );
    }
    Ok(Outcome::Success)
}

/// A path at uniform phase as a joint trajectory with t = phase × `duration_s`.
fn uniform_csv(q: nalgebra::DMatrix<f64>, duration_s: f64) -> Result<JointTrajectory> {
    let n = q.nrows();
    let times = (0..n)
        .map(|i| duration_s * i as f64 / (n - 1) as f64)
        .collect();
    Ok(JointTrajectory::new(times, q)?)
}
