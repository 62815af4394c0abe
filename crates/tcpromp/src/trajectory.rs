//! Joint trajectories and their CSV form: header `t,q1,...,qN` (s, rad), one row per step, and
//! their resampling to T steps (the ProMP's input, method.md §1).
//!
//! One header rule for every reader (`tcpromp encode`, `check`, the experiments): exactly
//! `t,q1,...,qN`. A tool-pose CSV (`t,x,y,z,qw,qx,qy,qz`) is rejected with a message that says
//! so, rather than being read as a 7-joint trajectory.

use crate::{Error, Result};
use nalgebra::DMatrix;
use std::fmt::Write as _;
use std::path::Path;

/// The most time steps a resampled trajectory or a ProMP may have. Far above any use (the paper
/// uses 30); it keeps a mistyped step count from asking for terabytes of memory.
pub const MAX_N_STEPS: usize = 100_000;

/// Checks a requested step count against [`MAX_N_STEPS`]; `what` names it in the error.
///
/// # Errors
/// [`Error::InvalidInput`] when `n_steps > MAX_N_STEPS`.
pub fn ensure_n_steps_bounded(what: &str, n_steps: usize) -> Result<()> {
    if n_steps > MAX_N_STEPS {
        return Err(Error::invalid(
            what,
            format!("{n_steps} steps; at most {MAX_N_STEPS} are supported"),
        ));
    }
    Ok(())
}

/// The largest absolute joint position a trajectory file may hold (rad, or m for prismatic
/// joints): 1000 rad is 159 turns, beyond any joint; a larger value is a unit or typing mistake
/// (degrees for radians, 1e308) and is refused where it is read, not carried into a fit as
/// overflowing numbers.
pub const MAX_JOINT_POSITION: f64 = 1000.0;

/// The header of a tool-pose trajectory CSV (`generalize`'s output, `ik-path`'s input).
const TOOL_POSE_HEADER: [&str; 8] = ["t", "x", "y", "z", "qw", "qx", "qy", "qz"];

/// A joint trajectory: strictly increasing times and an `n_steps × n_dofs` matrix (rows are time).
#[derive(Debug, Clone, PartialEq)]
pub struct JointTrajectory {
    /// Time of each step (s), strictly increasing.
    pub times: Vec<f64>,
    /// Joint positions, `n_steps × n_dofs`, rows are time.
    pub q: DMatrix<f64>,
}

impl JointTrajectory {
    /// Builds a validated trajectory.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] when `times` and `q` disagree, [`Error::InvalidInput`] for
    /// fewer than 2 steps or times that do not strictly increase, [`Error::NotFinite`] for NaN.
    pub fn new(times: Vec<f64>, q: DMatrix<f64>) -> Result<Self> {
        if times.len() != q.nrows() {
            return Err(Error::DimensionMismatch {
                what: "trajectory times".into(),
                expected: q.nrows(),
                found: times.len(),
            });
        }
        if times.len() < 2 {
            return Err(Error::invalid("joint trajectory", "needs at least 2 steps"));
        }
        crate::error::ensure_finite("trajectory times", &times)?;
        if let Some(i) = (1..q.nrows())
            .chain(0..1)
            .find(|&i| q.row(i).iter().any(|v| !v.is_finite()))
        {
            return Err(Error::NotFinite {
                what: "joint positions".into(),
                location: format!("step {i}"),
            });
        }
        if let Some(i) = times.windows(2).position(|w| w[1] <= w[0]) {
            return Err(Error::invalid(
                "trajectory times",
                format!(
                    "time must strictly increase, but step {} has t = {} after {}",
                    i + 1,
                    times[i + 1],
                    times[i]
                ),
            ));
        }
        Ok(JointTrajectory { times, q })
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.q.nrows()
    }

    /// Number of joints.
    pub fn n_dofs(&self) -> usize {
        self.q.ncols()
    }

    /// Joint positions of step `i` as a vector.
    pub fn step(&self, i: usize) -> Vec<f64> {
        self.q.row(i).iter().copied().collect()
    }

    /// Parses the CSV form; `source_name` names the input in errors.
    ///
    /// # Errors
    /// [`Error::Parse`] naming the line for a wrong header, a wrong number of fields, a value that
    /// is not a finite number, or times that do not strictly increase; when `n_dofs` is given, a
    /// header with another joint count is an error too.
    pub fn from_csv_str(text: &str, source_name: &str, n_dofs: Option<usize>) -> Result<Self> {
        let mut records = crate::io::csv_records(text);
        let header = records.next().ok_or_else(|| {
            Error::parse(source_name, 1, "empty file: expected a header t,q1,...,qN")
        })?;
        let header_line = header.line;
        let names: Vec<&str> = header.fields.clone();
        if names == TOOL_POSE_HEADER {
            return Err(Error::parse(
                source_name,
                header_line,
                format!(
                    "this is a tool-pose CSV ({}); expected a joint trajectory with header \
                     t,q1,...,qN (s, rad): convert the poses with `tcpromp ik-path --poses FILE`",
                    TOOL_POSE_HEADER.join(",")
                ),
            ));
        }
        let n = names.len().saturating_sub(1);
        let expected: Vec<String> = std::iter::once("t".to_string())
            .chain((1..=n).map(|k| format!("q{k}")))
            .collect();
        if n == 0 || names != expected {
            return Err(Error::parse(
                source_name,
                header_line,
                format!(
                    "expected the header t,q1,...,qN (time in s, joints in rad); found {:?}",
                    header.text
                ),
            ));
        }
        if let Some(d) = n_dofs {
            if d != n {
                return Err(Error::parse(
                    source_name,
                    header_line,
                    format!("the header has {n} joints, the robot has {d}"),
                ));
            }
        }
        let mut times = Vec::new();
        let mut values = Vec::new();
        for record in records {
            let (i, fields) = (record.line - 1, record.fields);
            if fields.len() != n + 1 {
                return Err(Error::parse(
                    source_name,
                    i + 1,
                    format!(
                        "expected {} fields (t and {n} joints), found {}",
                        n + 1,
                        fields.len()
                    ),
                ));
            }
            for (k, f) in fields.iter().enumerate() {
                let column = format!("{} ({})", k + 1, names[k]);
                let v = crate::io::parse_csv_number(source_name, i + 1, &column, f)?;
                if k == 0 {
                    if let Some(&prev) = times.last() {
                        if v <= prev {
                            return Err(Error::parse(
                                source_name,
                                i + 1,
                                format!("time {v} does not increase (previous {prev})"),
                            ));
                        }
                    }
                    times.push(v);
                } else {
                    if v.abs() > MAX_JOINT_POSITION {
                        return Err(Error::parse(
                            source_name,
                            i + 1,
                            format!(
                                "column {column} = {v:e} is beyond ±{MAX_JOINT_POSITION} (rad, or \
                                 m for prismatic joints); joint positions are in radians"
                            ),
                        ));
                    }
                    values.push(v);
                }
            }
        }
        if times.len() < 2 {
            return Err(Error::parse(
                source_name,
                0,
                "a joint trajectory needs at least 2 rows",
            ));
        }
        let q = DMatrix::from_row_slice(times.len(), n, &values);
        JointTrajectory::new(times, q)
    }

    /// Reads a CSV file (see [`JointTrajectory::from_csv_str`]).
    ///
    /// # Errors
    /// [`Error::Io`] or the parse errors.
    pub fn load(path: &Path, n_dofs: Option<usize>) -> Result<Self> {
        let text = crate::io::read_text(path)?;
        Self::from_csv_str(&text, &path.display().to_string(), n_dofs)
    }

    /// The joint names of the CSV header: `q1`, …, `qN`.
    pub fn dof_names(&self) -> Vec<String> {
        (1..=self.n_dofs()).map(|k| format!("q{k}")).collect()
    }

    /// Linear resampling to `n_steps` times uniform on [t₀, t_end] (`n_steps × n_dofs`, rows
    /// are time).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when `n_steps < 2` or above [`MAX_N_STEPS`].
    pub fn resample(&self, n_steps: usize) -> Result<DMatrix<f64>> {
        if n_steps < 2 {
            return Err(Error::invalid("n_steps", format!("{n_steps} < 2")));
        }
        ensure_n_steps_bounded("n_steps", n_steps)?;
        let t = &self.times;
        let (t0, t1) = (t[0], t[t.len() - 1]);
        let mut out = DMatrix::zeros(n_steps, self.n_dofs());
        let mut seg = 0;
        for s in 0..n_steps {
            let ts = t0 + (t1 - t0) * s as f64 / (n_steps - 1) as f64;
            while seg + 2 < t.len() && t[seg + 1] < ts {
                seg += 1;
            }
            let (ta, tb) = (t[seg], t[seg + 1]);
            let a = ((ts - ta) / (tb - ta)).clamp(0.0, 1.0);
            for d in 0..self.n_dofs() {
                out[(s, d)] = (1.0 - a) * self.q[(seg, d)] + a * self.q[(seg + 1, d)];
            }
        }
        Ok(out)
    }

    /// The CSV form, full precision.
    pub fn to_csv(&self) -> String {
        let mut s = String::from("t");
        for k in 1..=self.n_dofs() {
            let _ = write!(s, ",q{k}");
        }
        s.push('\n');
        for (i, t) in self.times.iter().enumerate() {
            let _ = write!(s, "{t}");
            for v in self.q.row(i).iter() {
                let _ = write!(s, ",{v}");
            }
            s.push('\n');
        }
        s
    }

    /// Writes the CSV form atomically.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, self.to_csv().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_exactly() {
        let q = DMatrix::from_fn(3, 7, |i, k| 0.1 * i as f64 - 0.37 * k as f64 + 1e-13);
        let t = JointTrajectory::new(vec![0.0, 0.5, 1.25], q).unwrap();
        let back = JointTrajectory::from_csv_str(&t.to_csv(), "x.csv", Some(7)).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn malformed_csv_names_the_line() {
        let cases = [
            ("", "expected a header"),
            ("t,q1,q3\n0,1,2\n1,1,2\n", "header"),
            ("t,q1,q2\n0,1\n", "x.csv:2"),
            ("t,q1,q2\n0,1,2\n1,abc,2\n", "x.csv:3"),
            ("t,q1,q2\n0,1,2\n1,NaN,2\n", "not finite"),
            ("t,q1,q2\n0,1,2\n0,1,2\n", "does not increase"),
            (
                "t,q1,q2\n0,1,2\n1,1e308,2\n",
                "x.csv:3: column 2 (q1) = 1e308 is beyond",
            ),
            ("t,q1,q2\n0,1,-1500\n1,1,2\n", "x.csv:2: column 3 (q2)"),
            ("t,q1,q2\n0,1,2\n", "at least 2"),
        ];
        for (text, needle) in cases {
            let e = JointTrajectory::from_csv_str(text, "x.csv", None)
                .expect_err(text)
                .to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
        }
        let e =
            JointTrajectory::from_csv_str("t,q1,q2\n0,1,2\n1,1,2\n", "x.csv", Some(7)).unwrap_err();
        assert!(e.to_string().contains("robot has 7"), "{e}");
    }

    #[test]
    fn one_header_rule_rejects_tool_poses_and_other_names() {
        let tool =
            "# generalised\nt,x,y,z,qw,qx,qy,qz\n0,0.3,0,0.2,1,0,0,0\n1,0.3,0.1,0.2,1,0,0,0\n";
        let e = JointTrajectory::from_csv_str(tool, "tool.csv", None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("tool.csv:2") && e.contains("tool-pose") && e.contains("t,q1,...,qN"),
            "{e}"
        );
        for (text, needle) in [
            ("x,q1\n0,1\n1,2\n", "x.csv:1"),
            ("t,a,b\n0,1,2\n1,1,2\n", "expected the header t,q1,...,qN"),
            ("t\n0\n1\n", "x.csv:1"),
            ("t,q1\n0,1\n1\n", "x.csv:3"),
            ("t,q1\n0,1\n1,abc\n", "not a number"),
        ] {
            let e = JointTrajectory::from_csv_str(text, "x.csv", None)
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
        }
        let spaced = JointTrajectory::from_csv_str("  # c\nt, q1\n0, 1\n1, 2\n", "x.csv", None);
        assert_eq!(spaced.unwrap().dof_names(), ["q1"]);
    }

    #[test]
    fn resamples_linearly() {
        let tr =
            JointTrajectory::from_csv_str("t,q1,q2\n0,0,1\n1,1,1\n3,3,-1\n", "x", None).unwrap();
        let r = tr.resample(4).unwrap();
        assert!((r[(1, 0)] - 1.0).abs() < 1e-12 && (r[(2, 0)] - 2.0).abs() < 1e-12);
        assert!((r[(3, 1)] + 1.0).abs() < 1e-12 && (r[(2, 1)] - 0.0).abs() < 1e-12);
        assert!(tr.resample(1).is_err());
        assert!(tr.resample(MAX_N_STEPS + 1).is_err());
    }
}
