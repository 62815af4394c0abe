//! Figure 7's mode classification: where a tool path passes each obstacle (see the module
//! documentation of [`super`]).

use super::*;

/// Where a tool path passes an obstacle (Figure 7), see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PassMode {
    /// Over the top.
    Above,
    /// On the left of the start→goal direction (n·(p − c) > 0).
    Left,
    /// On the right.
    Right,
    /// No crossing of the obstacle's plane, or crossings with different verdicts.
    Ambiguous,
}

impl PassMode {
    /// All four, in table order.
    pub const ALL: [PassMode; 4] = [
        PassMode::Above,
        PassMode::Left,
        PassMode::Right,
        PassMode::Ambiguous,
    ];

    /// The name used in result files.
    pub fn name(self) -> &'static str {
        match self {
            PassMode::Above => "above",
            PassMode::Left => "left",
            PassMode::Right => "right",
            PassMode::Ambiguous => "ambiguous",
        }
    }
}

/// Classifies how the tool path `path` passes the obstacle with enclosing cylinder `c` (rule in
/// the module documentation). `path` runs from its start to its goal.
pub fn classify_pass(path: &[Vector3<f64>], c: &Cylinder) -> PassMode {
    let (Some(first), Some(last)) = (path.first(), path.last()) else {
        return PassMode::Ambiguous;
    };
    let d = Vector3::new(last.x - first.x, last.y - first.y, 0.0);
    if d.norm() < 1e-9 {
        return PassMode::Ambiguous;
    }
    let u = d / d.norm();
    let n = Vector3::new(-u.y, u.x, 0.0);
    let axis = Vector3::new(c.x, c.y, 0.0);
    let station = |p: &Vector3<f64>| u.dot(&(Vector3::new(p.x, p.y, 0.0) - axis));
    let mut verdict: Option<PassMode> = None;
    for w in path.windows(2) {
        let (s0, s1) = (station(&w[0]), station(&w[1]));
        // A crossing: the signs differ, or the step ends exactly on the plane.
        if !((s0 < 0.0 && s1 >= 0.0) || (s0 > 0.0 && s1 <= 0.0)) {
            continue;
        }
        // s0 ≠ s1 here (s0 is strictly on one side, s1 on the other or on the plane).
        let t = s0 / (s0 - s1);
        let p = w[0] + (w[1] - w[0]) * t;
        let mode = if p.z > c.z_max {
            PassMode::Above
        } else if n.dot(&(Vector3::new(p.x, p.y, 0.0) - axis)) > 0.0 {
            PassMode::Left
        } else {
            PassMode::Right
        };
        match verdict {
            None => verdict = Some(mode),
            Some(v) if v != mode => return PassMode::Ambiguous,
            Some(_) => {}
        }
    }
    verdict.unwrap_or(PassMode::Ambiguous)
}

/// The trajectory's mode: the common verdict over all obstacles, ambiguous when they differ.
pub fn trajectory_mode(per_obstacle: &[PassMode]) -> PassMode {
    match per_obstacle.first() {
        Some(&m) if per_obstacle.iter().all(|&x| x == m) => m,
        _ => PassMode::Ambiguous,
    }
}
