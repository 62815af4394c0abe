//! A timed joint trajectory as JSON with the field names of ROS `trajectory_msgs/JointTrajectory`
//! (ROS 2 spelling of `builtin_interfaces/Duration`: `sec`, `nanosec`), the form rosbridge and
//! `ros2 topic pub` take:
//!
//! ```json
//! { "header": { "stamp": { "sec": 0, "nanosec": 0 }, "frame_id": "" },
//!   "joint_names": ["joint1", …],
//!   "points": [ { "positions": […], "velocities": […], "accelerations": […], "effort": [],
//!                 "time_from_start": { "sec": 0, "nanosec": 250000000 } }, … ] }
//! ```
//! A zero header stamp means "start now" to a ROS trajectory controller. Positions in rad (m for
//! prismatic joints), velocities in rad/s, accelerations in rad/s².

use crate::timing::TimedTrajectory;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `builtin_interfaces/Time` and `Duration`: whole seconds and nanoseconds (< 10⁹).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosTime {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0 ≤ nanosec < 10⁹.
    pub nanosec: u32,
}

impl RosTime {
    /// The nearest nanosecond to `seconds` (≥ 0).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a negative, non-finite or too large (≥ 2³¹ s) time.
    pub fn from_seconds(seconds: f64) -> Result<Self> {
        if !(seconds.is_finite() && seconds >= 0.0 && seconds < i32::MAX as f64) {
            return Err(Error::invalid(
                "time_from_start",
                format!("{seconds} s is not a time from 0 to 2³¹ s"),
            ));
        }
        let total_ns = (seconds * 1e9).round() as u64;
        Ok(RosTime {
            sec: (total_ns / 1_000_000_000) as i32,
            nanosec: (total_ns % 1_000_000_000) as u32,
        })
    }

    /// The time in seconds.
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosHeader {
    /// Start time; zero means "now" to a trajectory controller.
    pub stamp: RosTime,
    /// Frame id (unused by joint trajectories; empty).
    pub frame_id: String,
}

/// `trajectory_msgs/JointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosJointTrajectoryPoint {
    /// Joint positions (rad or m), one per joint name.
    pub positions: Vec<f64>,
    /// Joint velocities (rad/s or m/s).
    pub velocities: Vec<f64>,
    /// Joint accelerations (rad/s² or m/s²).
    pub accelerations: Vec<f64>,
    /// Joint efforts; empty (not commanded).
    pub effort: Vec<f64>,
    /// When the point is to be reached, from the header stamp.
    pub time_from_start: RosTime,
}

/// `trajectory_msgs/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosJointTrajectory {
    /// Header (zero stamp, empty frame).
    pub header: RosHeader,
    /// Joint names, in the order of every point's vectors.
    pub joint_names: Vec<String>,
    /// The points, in time order.
    pub points: Vec<RosJointTrajectoryPoint>,
}

impl RosJointTrajectory {
    /// The message of a timed trajectory, times rounded to the nanosecond.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a time beyond what `RosTime` holds.
    pub fn from_timed(trajectory: &TimedTrajectory) -> Result<Self> {
        let row = |m: &nalgebra::DMatrix<f64>, i: usize| m.row(i).iter().copied().collect();
        let points = (0..trajectory.n_steps())
            .map(|i| {
                Ok(RosJointTrajectoryPoint {
                    positions: row(&trajectory.q, i),
                    velocities: row(&trajectory.qd, i),
                    accelerations: row(&trajectory.qdd, i),
                    effort: Vec::new(),
                    time_from_start: RosTime::from_seconds(trajectory.times[i])?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(RosJointTrajectory {
            header: RosHeader {
                stamp: RosTime { sec: 0, nanosec: 0 },
                frame_id: String::new(),
            },
            joint_names: trajectory.joint_names.clone(),
            points,
        })
    }

    /// The JSON text (pretty, numbers in shortest round-trip form).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a joint trajectory always serialises")
    }

    /// Parses the JSON text; `source_name` names the input in errors.
    ///
    /// # Errors
    /// [`Error::Parse`] naming the line for malformed JSON or missing/unknown fields, and for
    /// points whose vectors do not match the joint names.
    pub fn from_json(text: &str, source_name: &str) -> Result<Self> {
        let m: RosJointTrajectory = serde_json::from_str(text)
            .map_err(|e| Error::parse(source_name, e.line(), e.to_string()))?;
        let n = m.joint_names.len();
        for (i, p) in m.points.iter().enumerate() {
            for (what, v) in [
                ("positions", &p.positions),
                ("velocities", &p.velocities),
                ("accelerations", &p.accelerations),
            ] {
                if v.len() != n {
                    return Err(Error::parse(
                        source_name,
                        0,
                        format!(
                            "points[{i}].{what} has {} values for {n} joint names",
                            v.len()
                        ),
                    ));
                }
            }
        }
        Ok(m)
    }

    /// Writes the JSON atomically.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, self.to_json().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::{TimingLimits, time_parametrize};

    #[test]
    fn times_round_to_the_nanosecond() {
        let t = RosTime::from_seconds(2.000_000_000_6).unwrap();
        assert_eq!(t, RosTime { sec: 2, nanosec: 1 });
        assert_eq!(RosTime::from_seconds(0.25).unwrap().nanosec, 250_000_000);
        assert!((RosTime::from_seconds(1.5).unwrap().seconds() - 1.5).abs() < 1e-15);
        for bad in [-1.0, f64::NAN, 3e9] {
            assert!(RosTime::from_seconds(bad).is_err());
        }
    }

    #[test]
    fn a_message_round_trips_with_the_ros_field_names() {
        let limits =
            TimingLimits::new(vec!["a".into(), "b".into()], vec![1.0, 2.0], vec![3.0, 3.0])
                .unwrap();
        let q = nalgebra::DMatrix::from_fn(5, 2, |i, d| (i * (d + 1)) as f64 * 0.1);
        let timed = time_parametrize(&q, &limits, None).unwrap();
        let msg = RosJointTrajectory::from_timed(&timed).unwrap();
        let text = msg.to_json();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["joint_names"][1], "b");
        let p = &v["points"][4];
        for key in ["positions", "velocities", "accelerations", "effort"] {
            assert!(p[key].is_array(), "{key}");
        }
        assert!(p["time_from_start"]["sec"].is_u64() && p["time_from_start"]["nanosec"].is_u64());
        assert_eq!(RosJointTrajectory::from_json(&text, "m.json").unwrap(), msg);
        let short = text.replacen("\"b\"", "\"b\", \"c\"", 1);
        let e = RosJointTrajectory::from_json(&short, "m.json").unwrap_err();
        assert!(e.to_string().contains("points[0].positions"), "{e}");
    }
}
