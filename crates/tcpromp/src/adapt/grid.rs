//! Mode templates and feature via-point grids (paper §3.1, method.md §7).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | template | [`template_from`] | one demonstration generalised to the task's start and end, no via-points |
//! | t_via | [`feature_step`] | argmax_t \|f_t\| of the template (paper §4.1) |
//! | p_via grid | [`via_grid`] | equally spaced feature via-points of one mode |

use super::VIA_HALF_RANGE_M;
use crate::Result;
use crate::demo::{Mode, Trajectory};
use crate::generalize::{Task, Template, Variant};
use crate::geometry::Cylinder;
use nalgebra::{UnitQuaternion, Vector3};

/// `n` equally spaced values from `lo` to `hi` (the midpoint for n = 1).
pub fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![(lo + hi) / 2.0],
        _ => (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

/// The template of a prepared demonstration for a task from `start` to `end` with the given tool
/// orientations at both ends: the demonstration generalised without via-points (paper §3.1,
/// the paper's scalar variant; without via-points both variants agree).
///
/// # Errors
/// Those of the generaliser (too few steps, a demonstration without shape, non-finite input).
pub fn template_from(
    demonstration: &Trajectory,
    start: &Vector3<f64>,
    end: &Vector3<f64>,
    start_orientation: UnitQuaternion<f64>,
    end_orientation: UnitQuaternion<f64>,
) -> Result<Trajectory> {
    let mut task = Task::new(*start, *end);
    task.start_orientation = Some(start_orientation);
    task.end_orientation = Some(end_orientation);
    Template::from_trajectory(demonstration)?.generate(&task, Variant::Paper)
}

/// t_via of a template: the step of largest shape modulation |f_t| (paper §4.1).
///
/// # Errors
/// Those of [`Template::from_trajectory`].
pub fn feature_step(template: &Trajectory) -> Result<usize> {
    Ok(Template::from_trajectory(template)?.position.feature_step())
}

/// The feature via-point grid of `mode` around `obstacle` (its enclosing vertical cylinder),
/// centred on `template_point` (the template at t_via), `n` values per varied axis
/// (method.md §7): `above`: x and y within ± the obstacle radius of its axis (the paper's
/// ±R_safe of the bottle), z within ±[`VIA_HALF_RANGE_M`] of the template (n³ points);
/// `left` / `right`: x fixed at the template's, y and z within ±[`VIA_HALF_RANGE_M`] of the
/// template (n² points).
pub fn via_grid(
    mode: Mode,
    obstacle: &Cylinder,
    template_point: &Vector3<f64>,
    n: usize,
) -> Vec<Vector3<f64>> {
    via_grid_scaled(mode, obstacle, template_point, n, 1.0)
}

/// [`via_grid`] with every half range multiplied by `scale` (1: the paper's grid).
pub fn via_grid_scaled(
    mode: Mode,
    obstacle: &Cylinder,
    template_point: &Vector3<f64>,
    n: usize,
    scale: f64,
) -> Vec<Vector3<f64>> {
    let around = |c: f64, half: f64| linspace(c - half * scale, c + half * scale, n);
    let mut grid = Vec::new();
    match mode {
        Mode::Above => {
            for x in around(obstacle.x, obstacle.radius) {
                for y in around(obstacle.y, obstacle.radius) {
                    for z in around(template_point.z, VIA_HALF_RANGE_M) {
                        grid.push(Vector3::new(x, y, z));
                    }
                }
            }
        }
        Mode::Left | Mode::Right => {
            for y in around(template_point.y, VIA_HALF_RANGE_M) {
                for z in around(template_point.z, VIA_HALF_RANGE_M) {
                    grid.push(Vector3::new(template_point.x, y, z));
                }
            }
        }
    }
    grid
}

/// Mean and standard deviation per axis of a via-point grid: the N(μ_xyz, σ_xyz) that online
/// execution samples from (paper §3.1). An axis the grid does not vary has σ = 0.
pub fn grid_gaussian(grid: &[Vector3<f64>]) -> (Vector3<f64>, Vector3<f64>) {
    let n = grid.len().max(1) as f64;
    let mean = grid.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let var = grid.iter().fold(Vector3::zeros(), |a, p| {
        a + (p - mean).component_mul(&(p - mean))
    }) / n;
    (mean, var.map(f64::sqrt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_have_the_documented_sizes_and_ranges() {
        let b = Cylinder {
            x: 0.4,
            y: 0.0,
            z_min: 0.0,
            z_max: 0.2,
            radius: 0.03623,
        };
        let p = Vector3::new(0.4, 0.12, 0.1);
        let above = via_grid(Mode::Above, &b, &p, 3);
        assert_eq!(above.len(), 27);
        assert!(above.iter().all(|v| (v.x - 0.4).abs() <= 0.03623 + 1e-12));
        let left = via_grid(Mode::Left, &b, &p, 5);
        assert_eq!(left.len(), 25);
        let ymax = left.iter().map(|v| v.y).fold(f64::MIN, f64::max);
        assert!((ymax - 0.22).abs() < 1e-12);
        let (mean, std) = grid_gaussian(&left);
        assert!((mean - p).norm() < 1e-12 && std.x.abs() < 1e-15 && std.y > 0.05);
        assert_eq!(linspace(0.0, 1.0, 1), vec![0.5]);
    }
}
