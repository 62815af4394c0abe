//! `tcpromp ik`: inverse kinematics of a tool pose (or position) within the joint limits.

use super::common::{RobotArgs, check_position, parse_list};
use super::fk::{parse_joints, pose_parts, tidy};
use crate::Outcome;
use serde_json::json;
use tcpromp::robot::{Chain, IkOptions, IkReport, IkSolver, IkStatus, IkTarget};

/// Arguments of `tcpromp ik`.
#[derive(clap::Args)]
#[command(
    after_help = "The solver is a damped-least-squares (Levenberg-Marquardt) Jacobian IK \
    that keeps every joint within its limits. It starts from --initial (default: the robot's \
    home configuration; for xarm7 q = 0,-0.247,0,0.909,0,1.15644,0) and, if that fails, from up \
    to --restarts seeded random configurations. Converged means position error <= 0.01 mm and \
    rotation error <= 0.1 mrad.\n\n\
    Exit codes: 0 converged, 1 not converged (the best configuration found and its residuals \
    are printed, the reason goes to stderr), 2 bad input.\n\n\
    Examples:\n  \
    tcpromp ik --pose 0.4,0,0.228,0,1,0,0\n  \
    tcpromp ik --pose 0.4,0.1,0.3 --position-only --json\n  \
    tcpromp ik --pose 0.3,0,0.4,0,1,0,0 --robot xarm7-flange --initial 0,0,0,1,0,1,0"
)]
pub struct Args {
    /// Target tool pose in the robot base frame: position x,y,z (m) and unit quaternion
    /// qw,qx,qy,qz. With --position-only, x,y,z alone is enough (an orientation is ignored).
    #[arg(long, value_name = "X,Y,Z,QW,QX,QY,QZ", allow_hyphen_values = true)]
    pub pose: String,
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The solver's arguments `ik` and `ik-path` share.
#[derive(clap::Args)]
pub struct SolveArgs {
    /// Initial guess q1,...,qN (rad; m for prismatic joints), within the joint limits; of the
    /// first step for ik-path [default: the robot's home configuration].
    #[arg(long, value_name = "Q1,...,QN", allow_hyphen_values = true)]
    pub initial: Option<String>,
    /// Reach the position(s) only; the tool orientation is free.
    #[arg(long)]
    pub position_only: bool,
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Random restarts (seeded) after the initial guess (for ik-path: a step's warm start)
    /// fails.
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub restarts: usize,
    /// Seed of the random restarts.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
}

impl SolveArgs {
    /// The start (`--initial`, checked against `chain`, or its home) and the solver options.
    pub fn start(&self, chain: &Chain) -> anyhow::Result<(Vec<f64>, IkOptions)> {
        let initial = match &self.initial {
            Some(text) => parse_joints("--initial", text, chain)?,
            None => chain.home().to_vec(),
        };
        let options = IkOptions {
            restarts: self.restarts,
            seed: self.seed,
            ..IkOptions::default()
        };
        Ok((initial, options))
    }
}

/// Runs `tcpromp ik`.
pub fn run(args: &Args) -> anyhow::Result<Outcome> {
    let chain = args.solve.robot.load()?;
    let values = parse_list("--pose", &args.pose)?;
    check_position("--pose", &values[..values.len().min(3)])?;
    let target = match (values.len(), args.solve.position_only) {
        (7, false) => IkTarget::pose_wxyz(
            [values[0], values[1], values[2]],
            [values[3], values[4], values[5], values[6]],
        )
        .map_err(|e| anyhow::anyhow!("--pose: {e}"))?,
        (3 | 7, true) => IkTarget::position([values[0], values[1], values[2]])?,
        (n, false) => anyhow::bail!(
            "--pose: expected 7 comma-separated numbers x,y,z,qw,qx,qy,qz, got {n} (use \
             --position-only for x,y,z)"
        ),
        (n, true) => anyhow::bail!(
            "--pose: expected x,y,z (or x,y,z,qw,qx,qy,qz) with --position-only, got {n} numbers"
        ),
    };
    let (initial, options) = args.solve.start(&chain)?;
    let (tol_p, tol_r) = (options.position_tolerance_m, options.rotation_tolerance_rad);
    let mut solver = IkSolver::new(&chain, options)?;
    let report = solver.solve(&target, &initial)?;
    let names = chain.dof_names();
    let active: Vec<&str> = report.bounds_active.iter().map(|&d| names[d]).collect();
    let tool = *chain.fk(&report.q)?.tool();
    if args.json {
        let (p, w) = pose_parts(&tool);
        let out = json!({
            "robot": chain.name(),
            "status": report.status,
            "joint_names": names,
            "q": report.q,
            "position_error_m": report.position_error_m,
            "rotation_error_rad": report.rotation_error_rad,
            "iterations": report.iterations,
            "restarts": report.restarts,
            "bounds_active": active,
            "tool": {"position": p, "quaternion_wxyz": w},
        });
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        print_text(&report, &names, &active, args.solve.position_only);
    }
    if report.converged() {
        return Ok(Outcome::Success);
    }
    let why = match report.status {
        IkStatus::BoundsActive => format!("joints {} are held at their limits", active.join(", ")),
        _ => "the solver found no configuration closer to the target".to_string(),
    };
    eprintln!(
        "no solution: IK did not converge after {} restarts ({why}): position error {:.4} mm \
         (tolerance {:.4} mm), rotation error {:.4} mrad (tolerance {:.4} mrad); the pose may be \
         out of reach — try another --initial or more --restarts",
        report.restarts,
        report.position_error_m * 1e3,
        tol_p * 1e3,
        report.rotation_error_rad * 1e3,
        tol_r * 1e3
    );
    Ok(Outcome::NoSolution)
}

fn print_text(report: &IkReport, names: &[&str], active: &[&str], position_only: bool) {
    let status = match report.status {
        IkStatus::Converged => "converged",
        IkStatus::NotConverged => "NOT converged",
        IkStatus::BoundsActive => "NOT converged (joints at their limits)",
    };
    outln!("status: {status}");
    outln!("{:<16} {:>12}", "joint", "q");
    for (d, (name, q)) in names.iter().zip(&report.q).enumerate() {
        let mark = if report.bounds_active.contains(&d) {
            "  (at limit)"
        } else {
            ""
        };
        outln!("{name:<16} {:>12.6}{mark}", tidy(*q));
    }
    outln!(
        "position error: {:.3e} m{}",
        report.position_error_m,
        if position_only {
            " (position only)"
        } else {
            ""
        }
    );
    if !position_only {
        outln!("rotation error: {:.3e} rad", report.rotation_error_rad);
    }
    outln!(
        "iterations: {}, restarts: {}, joints at a limit: {}",
        report.iterations,
        report.restarts,
        if active.is_empty() {
            "none".to_string()
        } else {
            active.join(", ")
        }
    );
}
