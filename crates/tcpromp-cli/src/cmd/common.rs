//! Argument helpers shared by several subcommands.
#![allow(dead_code)] // until every subcommand that uses them has landed

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// Parses a comma-separated list of numbers, naming the option in errors.
pub fn parse_list(option: &str, text: &str) -> Result<Vec<f64>> {
    let values = text
        .split(',')
        .enumerate()
        .map(|(i, s)| {
            let s = s.trim();
            let v: f64 = s
                .parse()
                .with_context(|| format!("{option}: value {} ({s:?}) is not a number", i + 1))?;
            if !v.is_finite() {
                bail!("{option}: value {} ({s:?}) is not finite", i + 1);
            }
            Ok(v)
        })
        .collect::<Result<Vec<f64>>>()?;
    Ok(values)
}

/// Parses a list of exactly `n` numbers.
pub fn parse_fixed(option: &str, text: &str, n: usize) -> Result<Vec<f64>> {
    let v = parse_list(option, text)?;
    if v.len() != n {
        bail!(
            "{option}: expected {n} comma-separated numbers, got {}",
            v.len()
        );
    }
    Ok(v)
}

/// The `--robot` / `--tip` options of every subcommand that needs a robot model.
#[derive(clap::Args, Debug, Clone)]
pub struct RobotArgs {
    /// Robot model: `xarm7` (built-in xArm7 with the xArm Gripper, tool point link_tcp 0.172 m
    /// beyond the flange), `xarm7-flange` (built-in xArm7 without gripper, tool = flange link_eef),
    /// or a URDF file (a serial chain of revolute, continuous, prismatic and fixed joints).
    #[arg(long, value_name = "R", default_value = "xarm7")]
    pub robot: String,
    /// Tool link of a URDF robot [default: link_tcp if the file has it, else the end of the
    /// longest chain from the root link].
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
}

impl RobotArgs {
    /// Loads the robot these options name.
    pub fn load(&self) -> Result<tcpromp::robot::Chain> {
        load_robot(&self.robot, self.tip.as_deref())
    }
}

/// Loads a robot by built-in name or URDF path; `tip` only applies to URDF files.
pub fn load_robot(spec: &str, tip: Option<&str>) -> Result<tcpromp::robot::Chain> {
    use tcpromp::robot::{BUILTIN_ROBOTS, Chain, builtin};
    if let Some(chain) = builtin(spec) {
        if let Some(t) = tip {
            bail!(
                "--tip {t}: the built-in robot {spec} has a fixed tool; --tip applies to URDF files"
            );
        }
        return Ok(chain);
    }
    let path = std::path::Path::new(spec);
    let is_urdf = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("urdf") || e.eq_ignore_ascii_case("xml"));
    if !is_urdf && !path.is_file() {
        bail!(
            "--robot {spec}: not a built-in robot ({}) nor a .urdf file",
            BUILTIN_ROBOTS.join(", ")
        );
    }
    // The library's errors already name the file.
    Ok(Chain::from_urdf_file(path, tip)?)
}

/// Checks before any work is done that `path` can become an output file: its folder exists and
/// can be written, and it is not itself a folder. Commands call this for every output first, so
/// that a bad `--out` fails at once and never after another output file has been written. An
/// existing file is replaced (atomically) when the command succeeds.
pub fn check_output(option: &str, path: &Path) -> Result<()> {
    if path.is_dir() {
        bail!(
            "{option} {}: is a folder; give a file name inside it",
            path.display()
        );
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "{option} {}: the folder {} does not exist; create it first",
            path.display(),
            dir.display()
        );
    }
    check_writable(option, path, dir)
}

/// Checks before any work is done that `path` can become an output folder: it is a folder
/// already, or it does not exist and its parent folder does (the command creates it); either way
/// it can be written. An existing *file* there is refused by name.
pub fn check_output_dir(option: &str, path: &Path) -> Result<()> {
    if path.is_dir() {
        return check_writable(option, path, path);
    }
    if path.exists() {
        bail!(
            "{option} {}: a file of that name exists; give a folder (it is created when missing)",
            path.display()
        );
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        bail!(
            "{option} {}: the folder {} does not exist; create it first",
            path.display(),
            parent.display()
        );
    }
    check_writable(option, path, parent)
}

/// Creates the output folder `path` (after [`check_output_dir`]).
pub fn create_output_dir(option: &str, path: &Path) -> Result<()> {
    std::fs::create_dir_all(path)
        .with_context(|| format!("{option} {}: cannot create the folder", path.display()))
}

/// Writes and removes a probe file in `dir`, so that a read-only folder is reported before the
/// work, not after it.
fn check_writable(option: &str, path: &Path, dir: &Path) -> Result<()> {
    let probe = dir.join(format!(".tcpromp-write-probe.{}", std::process::id()));
    // create_new: never truncate a file of that name that someone else left there.
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => bail!(
            "{option} {}: cannot write in the folder {} ({e})",
            path.display(),
            dir.display()
        ),
    }
}

/// The file formats of a joint trajectory output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TrajectoryFormat {
    /// The CSV `t,q1,...,qN` only.
    Csv,
    /// The CSV and, beside it, `NAME.ros.json`: a ROS `trajectory_msgs/JointTrajectory` with
    /// times, velocities and accelerations within the limits.
    RosJson,
}

/// The options of every command that writes a joint trajectory: its formats and, for the ROS
/// form, the time parametrisation.
#[derive(clap::Args, Debug, Clone)]
pub struct TrajectoryOutputArgs {
    /// Output formats: `csv`, or `ros-json` for the CSV plus a ROS JointTrajectory JSON
    /// (NAME.ros.json beside each CSV) timed rest to rest within the robot's URDF velocity
    /// limits and --max-acceleration.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: TrajectoryFormat,
    /// Duration of the trajectory (s) [default: the shortest the URDF velocity limits and
    /// --max-acceleration allow, rounded up to 0.01 s]. A duration shorter than the limits
    /// allow is refused (exit 2), never stretched silently.
    #[arg(long, value_name = "SECONDS", allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Joint acceleration limit of the timing (rad/s²), the same for every joint; URDF files
    /// carry no acceleration limits.
    #[arg(long, value_name = "RAD_PER_S2", default_value_t = tcpromp::timing::DEFAULT_MAX_ACCELERATION)]
    pub max_acceleration: f64,
}

impl TrajectoryOutputArgs {
    /// The ROS JSON path that goes with a CSV path: the same folder and stem, `.ros.json`.
    pub fn ros_path(csv: &Path) -> PathBuf {
        let stem = csv
            .file_stem()
            .map_or_else(|| "trajectory".into(), |s| s.to_string_lossy().into_owned());
        csv.with_file_name(format!("{stem}.ros.json"))
    }

    /// Checks the option values (before any work).
    pub fn validate(&self) -> Result<()> {
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                bail!("--duration {d}: must be a positive number of seconds");
            }
        }
        if !(self.max_acceleration.is_finite() && self.max_acceleration > 0.0) {
            bail!(
                "--max-acceleration {}: must be a positive number (rad/s²)",
                self.max_acceleration
            );
        }
        Ok(())
    }

    /// Checks the option values and the output paths that go with `csv` before any work (see
    /// [`check_output`]).
    pub fn check(&self, option: &str, csv: &Path) -> Result<()> {
        self.validate()?;
        check_output(option, csv)?;
        if self.format == TrajectoryFormat::RosJson {
            check_output(option, &Self::ros_path(csv))?;
        }
        Ok(())
    }

    /// Times a path (n_steps × n_dofs at uniform phase) rest to rest within the robot's URDF
    /// velocity limits, `--max-acceleration` and `--duration`; `name` names the trajectory in a
    /// refusal.
    pub fn time(
        &self,
        name: &str,
        q: &nalgebra::DMatrix<f64>,
        chain: &tcpromp::robot::Chain,
    ) -> Result<tcpromp::timing::TimedTrajectory> {
        let limits = tcpromp::timing::TimingLimits::from_chain(chain, self.max_acceleration)?;
        tcpromp::timing::time_parametrize(q, &limits, self.duration)
            .with_context(|| format!("--duration for {name}"))
    }

    /// Writes the CSV and, with `--format ros-json`, the ROS JSON of `timed` beside it (each
    /// atomically); returns the paths written.
    pub fn write(
        &self,
        csv: &Path,
        trajectory: &tcpromp::trajectory::JointTrajectory,
        timed: &tcpromp::timing::TimedTrajectory,
    ) -> Result<Vec<PathBuf>> {
        let ros = match self.format {
            TrajectoryFormat::Csv => None,
            TrajectoryFormat::RosJson => Some(tcpromp::ros::RosJointTrajectory::from_timed(timed)?),
        };
        trajectory.save(csv)?;
        let mut written = vec![csv.to_path_buf()];
        if let Some(msg) = ros {
            let path = Self::ros_path(csv);
            msg.save(&path)?;
            written.push(path);
        }
        Ok(written)
    }
}

/// Checks a position given on the command line against the physical range
/// ([`tcpromp::io::MAX_POSITION_M`]).
pub fn check_position(option: &str, xyz: &[f64]) -> Result<()> {
    Ok(tcpromp::io::ensure_position_in_range(option, xyz)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_parse_and_errors_name_the_option_and_position() {
        assert_eq!(
            parse_list("--q", "1, 2.5,-3").unwrap(),
            vec![1.0, 2.5, -3.0]
        );
        let e = parse_list("--q", "1,x").unwrap_err().to_string();
        assert!(e.contains("--q") && e.contains("value 2"), "{e}");
        let e = parse_list("--q", "1,NaN").unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
        let e = parse_fixed("--q", "1,2", 7).unwrap_err().to_string();
        assert!(e.contains("expected 7"), "{e}");
    }

    #[test]
    fn outputs_in_missing_folders_or_onto_folders_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        check_output("--out", &dir.path().join("a.csv")).unwrap();
        let e = check_output("--out", &dir.path().join("no/a.csv")).unwrap_err();
        assert!(e.to_string().contains("does not exist"), "{e}");
        let e = check_output("--out", dir.path()).unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
        check_output("--out", Path::new("plain.csv")).unwrap();
        let file = dir.path().join("f");
        std::fs::write(&file, "x").unwrap();
        let e = check_output_dir("--out", &file).unwrap_err().to_string();
        assert!(e.contains("a file of that name exists"), "{e}");
        check_output_dir("--out", &dir.path().join("new")).unwrap();
        let e = check_output_dir("--out", &dir.path().join("no/new")).unwrap_err();
        assert!(e.to_string().contains("does not exist"), "{e}");
        assert_eq!(
            TrajectoryOutputArgs::ros_path(Path::new("out/mean.csv")),
            Path::new("out/mean.ros.json")
        );
    }
}
