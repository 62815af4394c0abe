//! Argument helpers shared by several subcommands.
#![allow(dead_code)] // until every subcommand that uses them has landed

use anyhow::{Context, Result, bail};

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

/// Checks before any work is done that `path` can become an output file: its folder exists, is
/// writable (a probe file is created and removed there, the way the atomic write will create
/// its temporary file) and `path` is not itself a folder. Commands call this for every output
/// first, so that a bad `--out` fails at once and never after another output file has been
/// written or an optimisation has run.
pub fn check_output(option: &str, path: &std::path::Path) -> Result<()> {
    if path.is_dir() {
        bail!(
            "{option} {}: is a folder; give a file name inside it",
            path.display()
        );
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => std::path::Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "{option} {}: the folder {} does not exist; create it first",
            path.display(),
            dir.display()
        );
    }
    let probe = dir.join(format!(".tcpromp-probe.{}", std::process::id()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => bail!(
            "{option} {}: cannot write in the folder {} ({e})",
            path.display(),
            dir.display()
        ),
    }
    Ok(())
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
        check_output("--out", std::path::Path::new("plain.csv")).unwrap();
    }
}
