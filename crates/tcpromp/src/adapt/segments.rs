//! Segment boundaries for several obstacles (paper §3.2, method.md §7).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | s | `along` | parameter of a point's projection on the start–end line (0 at start, 1 at end) |
//! | gap | [`BoundaryKind::Between`] | horizontal free distance between two neighbouring footprints (m) |
//! | b_m | [`SegmentBounds::end`] | boundary between segment m and m + 1 |
//!
//! One segment per obstacle, in the order of their projections on the start–end line. The
//! boundary between neighbours a and b, in this order:
//! 1. the gap fits the tool (gap ≥ 2 r_tool + 2 · fine-tuning extra): the midpoint of the two
//!    axes, at the height of the start–end line there (paper: "the middle point between two
//!    obstacles"; Figure 5a);
//! 2. else, when the start–end line itself passes clear of every danger zone there, the point of
//!    the line (the paper's Figure 4 scene: the path runs beside three obstacles whose gaps do not
//!    fit the gripper; our reading, as the paper gives no boundary for that scene);
//! 3. else the midpoint above: the axes' midpoint at the higher top + [`ABOVE_MARGIN_M`] +
//!    [`FINE_TUNE_EXTRA_M`] (paper: "the middle point above"; Figure 5b), unless that height is
//!    beyond a wall, which leaves no boundary: [`Error::NoSolution`] with the reason.

use super::fine_tune::danger;
use super::{ABOVE_MARGIN_M, FINE_TUNE_EXTRA_M, TOOL_SPHERE_RADIUS_M};
use crate::demo::Mode;
use crate::geometry::{Cylinder, Wall};
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// How a segment boundary was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryKind {
    /// The task's start or end.
    TaskEnd,
    /// The midpoint between two obstacles (the gap fits the tool).
    Between,
    /// On the start–end line beside the obstacles (the line is clear there).
    Beside,
    /// The midpoint above two obstacles.
    Above,
}

/// One segment: the obstacle it passes and its local start and end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentBounds {
    /// Index of the obstacle in the scene.
    pub obstacle: usize,
    /// Local start (m).
    pub start: Vector3<f64>,
    /// Local end (m).
    pub end: Vector3<f64>,
    /// How the end was chosen.
    pub end_kind: BoundaryKind,
    /// Parameter of the end on the start–end line (0..1), for interpolating orientations.
    pub end_along: f64,
}

/// The highest z the walls allow for a point (+∞ without an upper wall).
pub fn wall_z_limit(walls: &[Wall]) -> f64 {
    walls
        .iter()
        .filter(|w| w.normal.z > 1e-9 && w.normal.x.abs() < 1e-9 && w.normal.y.abs() < 1e-9)
        .map(|w| w.offset / w.normal.z)
        .fold(f64::INFINITY, f64::min)
}

fn along(start: &Vector3<f64>, end: &Vector3<f64>, p: &Vector3<f64>) -> f64 {
    let d = Vector3::new(end.x - start.x, end.y - start.y, 0.0);
    let n2 = d.norm_squared();
    if n2 < 1e-24 {
        return 0.5;
    }
    (Vector3::new(p.x - start.x, p.y - start.y, 0.0).dot(&d) / n2).clamp(0.0, 1.0)
}

/// The segments of a task from `start` to `end` past the obstacles' `footprints` (see the module
/// documentation).
///
/// # Errors
/// [`Error::InvalidInput`] without obstacles; [`Error::NoSolution`] when two neighbours leave no
/// boundary (gap too narrow, the line blocked, and the point above beyond a wall).
pub fn segments(
    footprints: &[Cylinder],
    start: &Vector3<f64>,
    end: &Vector3<f64>,
    walls: &[Wall],
) -> Result<Vec<SegmentBounds>> {
    if footprints.is_empty() {
        return Err(Error::invalid(
            "scene obstacles",
            "Algorithm 2 needs at least one obstacle to move around",
        ));
    }
    let mut order: Vec<(f64, usize)> = footprints
        .iter()
        .enumerate()
        .map(|(i, o)| (along(start, end, &Vector3::new(o.x, o.y, 0.0)), i))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let z_limit = wall_z_limit(walls);
    let mut out = Vec::with_capacity(order.len());
    let mut prev = *start;
    for (k, &(_, i)) in order.iter().enumerate() {
        let (p_end, kind, s_end) = if let Some(&(_, j)) = order.get(k + 1) {
            let (a, b) = (&footprints[i], &footprints[j]);
            let axis = ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt();
            let gap = axis - a.radius - b.radius;
            let mid = Vector3::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0, 0.0);
            let s = along(start, end, &mid);
            let line = start + s * (end - start);
            let line_clear = footprints.iter().all(|o| {
                Mode::ALL
                    .iter()
                    .all(|&m| danger(m, o, &line).0 <= -FINE_TUNE_EXTRA_M)
            });
            if gap >= 2.0 * (TOOL_SPHERE_RADIUS_M + FINE_TUNE_EXTRA_M) {
                (Vector3::new(mid.x, mid.y, line.z), BoundaryKind::Between, s)
            } else if line_clear {
                (line, BoundaryKind::Beside, s)
            } else {
                let z = a.z_max.max(b.z_max) + ABOVE_MARGIN_M + FINE_TUNE_EXTRA_M;
                if !(z.is_finite() && z <= z_limit) {
                    return Err(Error::NoSolution(format!(
                        "no segment boundary between obstacles {i} and {j}: their gap {gap:.3} m \
                         does not fit the tool ({:.3} m), the start–end line is blocked there, \
                         and the point above them (z {z:.3} m) is beyond the wall at z {z_limit:.3} m",
                        2.0 * TOOL_SPHERE_RADIUS_M
                    )));
                }
                (Vector3::new(mid.x, mid.y, z), BoundaryKind::Above, s)
            }
        } else {
            (*end, BoundaryKind::TaskEnd, 1.0)
        };
        out.push(SegmentBounds {
            obstacle: i,
            start: prev,
            end: p_end,
            end_kind: kind,
            end_along: s_end,
        });
        prev = p_end;
    }
    Ok(out)
}

/// The segment that a "no safe movement" reason of [`crate::adapt::plan()`] is about, in a task
/// of `n_segments` segments: a reason about the start pose is segment 0's, one about the end pose
/// the last segment's, one about boundary k (between segments k − 1 and k) segment k − 1's (the
/// first one that cannot be completed: it has to end there). `None` when the reason names no pose
/// (e.g. no boundary between two obstacles) or the index is out of range.
pub fn no_solution_segment(reason: &str, n_segments: usize) -> Option<usize> {
    let k = if reason.contains("the start ") {
        Some(0)
    } else if reason.contains("the end ") {
        n_segments.checked_sub(1)
    } else {
        reason.split("the boundary ").nth(1).and_then(|rest| {
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            digits.parse::<usize>().ok().and_then(|b| b.checked_sub(1))
        })
    };
    k.filter(|&k| k < n_segments)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_solution_reasons_name_their_segment() {
        let at = |what: &str| {
            format!(
                "the robot collides at the {what} pose (0.4, 0.1, 0.2) in every IK solution found"
            )
        };
        assert_eq!(no_solution_segment(&at("start"), 3), Some(0));
        assert_eq!(no_solution_segment(&at("end"), 3), Some(2));
        assert_eq!(no_solution_segment(&at("boundary 2"), 3), Some(1));
        assert_eq!(no_solution_segment(&at("boundary 1"), 3), Some(0));
        assert_eq!(
            no_solution_segment(
                "the boundary 1 (0.4, 0.0, 0.3) is 2.0 mm inside obstacle 1",
                3
            ),
            Some(0)
        );
        assert_eq!(no_solution_segment(&at("boundary 7"), 3), None);
        assert_eq!(
            no_solution_segment("no segment boundary between obstacles 0 and 1: ...", 3),
            None
        );
    }

    fn can(x: f64, y: f64, top: f64) -> Cylinder {
        Cylinder {
            x,
            y,
            z_min: 0.0,
            z_max: top,
            radius: 0.033,
        }
    }

    #[test]
    fn boundaries_follow_the_three_rules() {
        let (s, e) = (Vector3::new(0.2, 0.0, 0.1), Vector3::new(0.7, 0.0, 0.1));
        // Wide gap (0.234 m ≥ 2 × (0.10 + 0.005)): between.
        let w = segments(&[can(0.55, 0.0, 0.2), can(0.25, 0.0, 0.2)], &s, &e, &[]).unwrap();
        assert_eq!(w.len(), 2);
        assert_eq!(w[0].obstacle, 1);
        assert_eq!(w[0].end_kind, BoundaryKind::Between);
        assert!((w[0].end - Vector3::new(0.4, 0.0, 0.1)).norm() < 1e-12);
        assert_eq!(w[1].start, w[0].end);
        // Narrow gap on the line: above.
        let a = segments(&[can(0.4, 0.0, 0.15), can(0.48, 0.0, 0.15)], &s, &e, &[]).unwrap();
        assert_eq!(a[0].end_kind, BoundaryKind::Above);
        assert!((a[0].end.z - (0.15 + ABOVE_MARGIN_M + FINE_TUNE_EXTRA_M)).abs() < 1e-12);
        // Narrow gap beside the line: beside.
        let b = segments(&[can(0.4, 0.2, 0.4), can(0.48, 0.2, 0.4)], &s, &e, &[]).unwrap();
        assert_eq!(b[0].end_kind, BoundaryKind::Beside);
        // Narrow, on the line, too high: no boundary.
        let wall = Wall::new(Vector3::z(), 0.575).unwrap();
        let err = segments(&[can(0.4, 0.0, 1.0), can(0.48, 0.0, 1.0)], &s, &e, &[wall]);
        assert!(matches!(err, Err(Error::NoSolution(_))));
    }
}
