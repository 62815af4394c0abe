//! `tcpromp generalize`: one demonstration generalised to a new start, end and via-points
//! (paper §2.1.1).

use crate::Outcome;
use crate::cmd::common::{check_output, check_position, parse_fixed, parse_list};
use anyhow::{Context, bail};
use nalgebra::{UnitQuaternion, Vector3};
use std::path::PathBuf;
use tcpromp::demo::{self, load_camera_to_base, load_csv, write_csv};
use tcpromp::generalize::{Task, Template, Variant};
use tcpromp::metrics::{start_end_errors, via_point_errors};

/// Arguments of `tcpromp generalize`.
#[derive(clap::Args)]
pub struct Args {
    /// Demonstration CSV `t,x,y,z,qw,qx,qy,qz` (s, m).
    #[arg(long)]
    pub demo: PathBuf,
    /// Optional camera → base transform of the demonstration: a 4×4 matrix as JSON (nested array)
    /// or CSV (4 lines of 4 numbers).
    #[arg(long)]
    pub camera_to_base: Option<PathBuf>,
    /// New start x,y,z, m (robot base frame).
    #[arg(long, allow_hyphen_values = true)]
    pub start: String,
    /// New end x,y,z, m.
    #[arg(long, allow_hyphen_values = true)]
    pub end: String,
    /// Via-point STEP,x,y,z (STEP indexes the T output steps, 0 = start); repeatable.
    #[arg(long = "via", allow_hyphen_values = true)]
    pub via: Vec<String>,
    /// Via-point rule: paper (scalar k) or exact (rotation + scale, passes through each via-point).
    #[arg(long, default_value = "paper")]
    pub variant: String,
    /// Number of output steps T.
    #[arg(long, default_value_t = demo::DEFAULT_N_STEPS)]
    pub steps: usize,
    /// New start orientation w,x,y,z (default: the demonstration's).
    #[arg(long, allow_hyphen_values = true)]
    pub start_orientation: Option<String>,
    /// New end orientation w,x,y,z (default: the demonstration's).
    #[arg(long, allow_hyphen_values = true)]
    pub end_orientation: Option<String>,
    /// Output CSV `t,x,y,z,qw,qx,qy,qz`.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_quaternion(option: &str, text: &str) -> anyhow::Result<UnitQuaternion<f64>> {
    let v = parse_fixed(option, text, 4)?;
    tcpromp::io::unit_quaternion([v[0], v[1], v[2], v[3]]).map_err(|norm| {
        anyhow::anyhow!(
            "{option}: quaternion w,x,y,z has norm {norm:.6}, more than {} from 1; give a unit \
             quaternion",
            tcpromp::io::UNIT_QUATERNION_TOLERANCE
        )
    })
}

/// Runs `tcpromp generalize`.
pub fn run(args: &Args) -> anyhow::Result<Outcome> {
    let variant: Variant = args.variant.parse()?;
    if args.steps < 3 || args.steps > tcpromp::trajectory::MAX_N_STEPS {
        bail!(
            "--steps {}: give 3 to {} output steps",
            args.steps,
            tcpromp::trajectory::MAX_N_STEPS
        );
    }
    check_output("--out", &args.out)?;
    let start = parse_fixed("--start", &args.start, 3)?;
    check_position("--start", &start)?;
    let end = parse_fixed("--end", &args.end, 3)?;
    check_position("--end", &end)?;
    let (start, end) = (
        Vector3::from_column_slice(&start),
        Vector3::from_column_slice(&end),
    );
    let mut task = Task::new(start, end);
    for (i, v) in args.via.iter().enumerate() {
        let values = parse_list("--via", v)?;
        if values.len() != 4 {
            bail!(
                "--via #{}: expected STEP,x,y,z, got {} numbers",
                i + 1,
                values.len()
            );
        }
        check_position(&format!("--via #{}", i + 1), &values[1..])?;
        let step = values[0];
        if step < 0.0 || step.fract().abs() > 0.0 || step >= args.steps as f64 {
            bail!(
                "--via #{}: STEP {step} must be a whole number in 1..={}",
                i + 1,
                args.steps.saturating_sub(2)
            );
        }
        task = task.with_via(step as usize, Vector3::new(values[1], values[2], values[3]));
    }
    if let Some(q) = &args.start_orientation {
        task.start_orientation = Some(parse_quaternion("--start-orientation", q)?);
    }
    if let Some(q) = &args.end_orientation {
        task.end_orientation = Some(parse_quaternion("--end-orientation", q)?);
    }
    let mut raw = load_csv(&args.demo)?;
    if let Some(path) = &args.camera_to_base {
        raw = raw.transformed(&load_camera_to_base(path)?);
    }
    let prepared = demo::prepare(&raw, args.steps)?;
    let template = Template::from_trajectory(&prepared)?;
    let trajectory = template
        .generate(&task, variant)
        .with_context(|| format!("generalising {}", args.demo.display()))?;
    write_csv(&args.out, &trajectory)?;
    let (e_start, e_end) = start_end_errors(&trajectory.positions, &start, &end)?;
    println!(
        "wrote {} ({} steps, variant {:?}); start error {:.3e} m, end error {:.3e} m",
        args.out.display(),
        trajectory.len(),
        variant,
        e_start,
        e_end
    );
    for (via, err) in task
        .via_points
        .iter()
        .zip(via_point_errors(&trajectory.positions, &task.via_points)?)
    {
        println!("via-point at step {}: error {err:.3e} m", via.step);
    }
    println!(
        "feature step (argmax |f|) of this demonstration: {}",
        template.position.feature_step()
    );
    Ok(Outcome::Success)
}
