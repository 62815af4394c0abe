//! `tcpromp ik-path --poses TOOL.csv --out JOINTS.csv`: trajectory IK, warm-started step by step.

use super::common::{TrajectoryFormat, TrajectoryOutputArgs};
use super::ik::SolveArgs;
use crate::Outcome;
use std::path::PathBuf;
use tcpromp::robot::IkTarget;
use tcpromp::trajectory::JointTrajectory;

/// Arguments of `tcpromp ik-path`.
#[derive(clap::Args)]
#[command(
    after_help = "Each step starts from the previous step's solution; the first from \
    --initial (default: the robot's home configuration) with seeded random restarts if needed. \
    Nothing is written unless every step converges.\n\n\
    The CSV keeps the times of the tool trajectory. With --format ros-json, JOINTS.ros.json beside \
    it holds the same steps as a ROS trajectory_msgs/JointTrajectory, retimed rest to rest within \
    the URDF velocity limits and --max-acceleration (the steps are taken as equally spaced in \
    phase, as `generalize` writes them).\n\n\
    Example:\n  \
    tcpromp generalize --demo data/demos/right.csv --start 0.25,0,0.10 --end 0.55,0,0.10 --out tool.csv\n  \
    tcpromp ik-path --poses tool.csv --out joints.csv\n  \
    tcpromp check --scene scenes/single_obstacle.toml --trajectory joints.csv"
)]
pub struct Args {
    /// Tool trajectory CSV `t,x,y,z,qw,qx,qy,qz` (s, m; robot base frame), e.g. from `generalize`.
    #[arg(long)]
    pub poses: PathBuf,
    /// Output joint trajectory CSV `t,q1,...,qN` (s, rad).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub solve: SolveArgs,
    #[command(flatten)]
    pub output: TrajectoryOutputArgs,
}

/// Solves every step and writes the joint trajectory when all converge.
pub fn run(args: &Args) -> anyhow::Result<Outcome> {
    args.output.check("--out", &args.out)?;
    if let (Some(d), TrajectoryFormat::Csv) = (args.output.duration, args.output.format) {
        anyhow::bail!(
            "--duration {d}: applies to the ROS timing; add --format ros-json (the CSV keeps the \
             times of --poses)"
        );
    }
    let chain = args.solve.robot.load()?;
    let poses = tcpromp::demo::load_csv(&args.poses)?;
    let (initial, options) = args.solve.start(&chain)?;
    let targets = IkTarget::along(&poses, args.solve.position_only)?;
    let report = chain.ik_trajectory(&targets, &initial, options)?;
    if let Some(why) = report.failure() {
        eprintln!(
            "no solution: {why}; nothing written to {}",
            args.out.display()
        );
        return Ok(Outcome::NoSolution);
    }
    let q = report.joint_matrix(chain.n_dofs());
    let timed = args
        .output
        .time(&args.out.display().to_string(), &q, &chain)?;
    let trajectory = JointTrajectory::new(poses.times_s.clone(), q)?;
    let written = args.output.write(&args.out, &trajectory, &timed)?;
    let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    let worst_p = report
        .steps
        .iter()
        .map(|s| s.position_error_m)
        .fold(0.0, f64::max);
    let worst_r = report
        .steps
        .iter()
        .map(|s| s.rotation_error_rad)
        .fold(0.0, f64::max);
    outln!(
        "{} steps converged (max position error {:.2e} m, rotation error {:.2e} rad, largest joint step {:.4} rad); wrote {}",
        report.steps.len(),
        worst_p,
        worst_r,
        report.max_joint_step(),
        names.join(", ")
    );
    if args.output.format == TrajectoryFormat::RosJson {
        outln!(
            "ROS trajectory timed rest to rest in {:.2} s (shortest within the limits {:.3} s: URDF \
             velocity limits, {} rad/s²)",
            timed.duration_s,
            timed.min_duration_s,
            args.output.max_acceleration
        );
    }
    Ok(Outcome::Success)
}
