//! The quick safety test of the tool (a sphere) and the paper's fine-tuning (§3.1, method.md §7).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | footprint | [`footprint`] | the vertical cylinder enclosing an obstacle (identity for a cylinder) |
//! | r_tool | [`TOOL_SPHERE_RADIUS_M`] | radius of the sphere that models the tool |
//! | deficit | [`danger`] | how far the tool point is inside a danger zone (≤ 0: safe) |
//!
//! Safe, for one obstacle: the tool point is at least [`ABOVE_MARGIN_M`] above the obstacle's
//! top, or its horizontal distance to the axis exceeds r_tool + the obstacle's radius. Spheres
//! and boxes are tested by their enclosing vertical cylinder: conservative beside and above them
//! (passing beneath a floating obstacle is not a mode).

use super::{ABOVE_MARGIN_M, FINE_TUNE_EXTRA_M, FINE_TUNE_ROUNDS, TOOL_SPHERE_RADIUS_M};
use crate::Result;
use crate::demo::{Mode, Trajectory};
use crate::generalize::{Task, Template, Variant};
use crate::geometry::{Cylinder, Obstacle};
use nalgebra::{UnitQuaternion, Vector3};

/// The vertical cylinder that encloses `obstacle` (a cylinder is its own footprint).
pub fn footprint(obstacle: &Obstacle) -> Cylinder {
    match obstacle {
        Obstacle::Cylinder(c) => *c,
        Obstacle::Sphere(s) => Cylinder {
            x: s.center.x,
            y: s.center.y,
            z_min: s.center.z - s.radius,
            z_max: s.center.z + s.radius,
            radius: s.radius,
        },
        Obstacle::Box(b) => {
            let (mut r, mut z_lo, mut z_hi) = (0.0_f64, f64::INFINITY, f64::NEG_INFINITY);
            for i in 0..8 {
                let s = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
                let local = Vector3::new(
                    s(1) * b.half_extents.x,
                    s(2) * b.half_extents.y,
                    s(4) * b.half_extents.z,
                );
                let c = b.rotation * local;
                r = r.max((c.x * c.x + c.y * c.y).sqrt());
                z_lo = z_lo.min(b.center.z + c.z);
                z_hi = z_hi.max(b.center.z + c.z);
            }
            Cylinder {
                x: b.center.x,
                y: b.center.y,
                z_min: z_lo,
                z_max: z_hi,
                radius: r,
            }
        }
    }
}

/// How far the tool point `p` is inside the danger zone of footprint `o` in `mode` (≤ 0: safe),
/// and the point moved to safety (z up for `above`, y away from the axis on the mode's side
/// otherwise, `left` is +y; z up to the margin in every mode when the point is already above
/// the top).
pub fn danger(mode: Mode, o: &Cylinder, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let horizontal = ((p.x - o.x).powi(2) + (p.y - o.y).powi(2)).sqrt();
    let lateral = o.radius + TOOL_SPHERE_RADIUS_M - horizontal;
    let vertical = o.z_max + ABOVE_MARGIN_M - p.z;
    let deficit = lateral.min(vertical);
    let mut moved = *p;
    match mode {
        Mode::Above => moved.z += vertical + FINE_TUNE_EXTRA_M,
        // Already above the top and only short of the margin (a segment that starts on a
        // boundary above two obstacles): the margin is the nearest safety, in every mode; a
        // sideways move would make the tool jump at the segment's first steps.
        Mode::Left | Mode::Right if p.z >= o.z_max => moved.z += vertical + FINE_TUNE_EXTRA_M,
        Mode::Left | Mode::Right => {
            let side = if mode == Mode::Left { 1.0 } else { -1.0 };
            // The y that puts the point at the safe horizontal distance on the mode's side.
            let need = o.radius + TOOL_SPHERE_RADIUS_M + FINE_TUNE_EXTRA_M;
            let dx = (p.x - o.x).abs().min(need);
            moved.y = o.y + side * (need * need - dx * dx).sqrt();
        }
    }
    (deficit, moved)
}

/// The paper's fine-tuning (§3.1): while some inner step of `trajectory` is inside a danger zone
/// of one of `footprints`, the most dangerous step is moved to safety, made a via-point, and the
/// trajectory regenerated (at most [`FINE_TUNE_ROUNDS`] rounds). A point that cannot be moved to
/// a finite place (above an infinitely high obstacle) ends the rounds: the ground-truth check
/// decides about such a trajectory.
///
/// # Errors
/// Those of the generaliser.
pub fn fine_tune(
    mode: Mode,
    footprints: &[Cylinder],
    template: &Template,
    mut task: Task,
    mut trajectory: Trajectory,
) -> Result<Trajectory> {
    let n = trajectory.positions.len();
    for _ in 0..FINE_TUNE_ROUNDS {
        let mut worst: Option<(f64, usize, Vector3<f64>)> = None;
        for (t, p) in trajectory.positions.iter().enumerate().take(n - 1).skip(1) {
            for o in footprints {
                let (d, moved) = danger(mode, o, p);
                if d > 0.0 && worst.is_none_or(|w| d > w.0) {
                    worst = Some((d, t, moved));
                }
            }
        }
        let Some((_, step, moved)) = worst else {
            break;
        };
        if !moved.iter().all(|v| v.is_finite()) {
            break;
        }
        task.via_points.retain(|v| v.step != step);
        task = task.with_via(step, moved);
        trajectory = template.generate(&task, Variant::Exact)?;
    }
    Ok(trajectory)
}

/// One generalised, fine-tuned tool trajectory: the template through `via` at `via_step`
/// (exact variant), with the given end orientations.
///
/// # Errors
/// Those of the generaliser.
#[allow(clippy::too_many_arguments)]
pub fn tool_trajectory(
    mode: Mode,
    footprints: &[Cylinder],
    template: &Template,
    start: &Vector3<f64>,
    end: &Vector3<f64>,
    orientations: (UnitQuaternion<f64>, UnitQuaternion<f64>),
    via_step: usize,
    via: &Vector3<f64>,
) -> Result<Trajectory> {
    let mut task = Task::new(*start, *end).with_via(via_step, *via);
    task.start_orientation = Some(orientations.0);
    task.end_orientation = Some(orientations.1);
    let first = template.generate(&task, Variant::Exact)?;
    fine_tune(mode, footprints, template, task, first)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Cuboid, Sphere};

    #[test]
    fn footprints_enclose_the_shapes_and_danger_moves_to_safety() {
        let s = footprint(&Obstacle::Sphere(Sphere {
            center: Vector3::new(0.3, 0.1, 0.2),
            radius: 0.05,
        }));
        assert!((s.z_max - 0.25).abs() < 1e-12 && (s.radius - 0.05).abs() < 1e-12);
        let b = footprint(&Obstacle::Box(Cuboid {
            center: Vector3::new(0.5, 0.0, 0.1),
            half_extents: Vector3::new(0.03, 0.04, 0.1),
            rotation: UnitQuaternion::identity(),
        }));
        assert!((b.radius - 0.05).abs() < 1e-12 && (b.z_min - 0.0).abs() < 1e-12);
        let o = Cylinder {
            x: 0.4,
            y: 0.0,
            z_min: 0.0,
            z_max: 0.2,
            radius: 0.036,
        };
        let p = Vector3::new(0.41, 0.05, 0.1);
        for mode in Mode::ALL {
            let (d, moved) = danger(mode, &o, &p);
            assert!(d > 0.0);
            assert!(danger(mode, &o, &moved).0 <= 0.0, "{mode:?}");
        }
        // Above the top but inside the margin: every mode only rises to the margin.
        let high = Vector3::new(0.41, 0.0, 0.21);
        for mode in Mode::ALL {
            let (d, moved) = danger(mode, &o, &high);
            assert!(d > 0.0 && danger(mode, &o, &moved).0 <= 0.0, "{mode:?}");
            assert!(
                (moved.xy() - high.xy()).norm() < 1e-15 && moved.z > high.z,
                "{mode:?}"
            );
        }
    }
}
