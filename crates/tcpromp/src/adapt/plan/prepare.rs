//! One (segment, mode) of the offline stage: training set, ProMP, Algorithm 1 and the refit, the
//! IK bands, the sweep of the grid and the threshold.

use super::boundary::{wxyz, xyz};
use super::file::summarize;
use super::{AdaptOptions, AdaptScene, ModePlan, SweepPoint, TrainingCounts};
use crate::adapt::ABOVE_MARGIN_M;
use crate::adapt::execute::{ModeRuntime, bounded_ik};
use crate::adapt::fine_tune::tool_trajectory;
use crate::adapt::grid::{feature_step, grid_gaussian, template_from, via_grid_scaled};
use crate::adapt::ik::{SegmentScene, ik_targets, joint_set, min_clearance_of};
use crate::adapt::segments::wall_z_limit;
use crate::constraints::ConstraintSet;
use crate::constraints::TaskConstraints;
use crate::demo::{Mode, Trajectory};
use crate::generalize::Template;
use crate::geometry::{Cylinder, RobotGeometry};
use crate::optimize::promp::initial_marginals;
use crate::optimize::robot::{default_verify_options, optimize_promp_unverified, range_kept};
use crate::optimize::{StepConstraints, optimize_marginals};
use crate::promp::{Basis, FitOptions, ProMp};
use crate::robot::{IkOptions, IkSolver};
use crate::{Error, Result};
use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use std::time::Instant;

/// Everything one (segment, mode) job needs.
pub(super) struct ModeJob<'a> {
    pub(super) scene: &'a AdaptScene,
    pub(super) footprints: &'a [Cylinder],
    pub(super) obstacle: usize,
    pub(super) start: Vector3<f64>,
    pub(super) end: Vector3<f64>,
    pub(super) orientations: (UnitQuaternion<f64>, UnitQuaternion<f64>),
    pub(super) q_start: &'a [f64],
    pub(super) q_end: &'a [f64],
    pub(super) opts: &'a AdaptOptions,
}

/// Scale of the via-point grid's ranges in the one retry of a mode the paper's grid excludes.
pub const WIDER_GRID_SCALE: f64 = 2.0;

pub(super) fn prepare_mode(
    job: &ModeJob<'_>,
    mode: Mode,
    demo: &Trajectory,
    grid_scale: f64,
) -> Result<ModePlan> {
    let clock = Instant::now();
    let scene = job.scene;
    let name = mode.name();
    let fp = job.footprints[job.obstacle];
    let exclude = |reason: String| {
        let mut m = ModePlan::excluded(mode, reason);
        m.offline_s = clock.elapsed().as_secs_f64();
        Ok(m)
    };
    if mode == Mode::Above {
        let need = fp.z_max + ABOVE_MARGIN_M;
        let limit = wall_z_limit(&scene.walls);
        if !need.is_finite() {
            return exclude(format!(
                "above: obstacle {} has no top (unbounded)",
                job.obstacle
            ));
        }
        if need > limit {
            return exclude(format!(
                "above: obstacle top {:.2} m is out of reach (the tool point would need z ≥ {need:.2} m; the wall is at z = {limit:.3} m)",
                fp.z_max
            ));
        }
    }
    let template = template_from(
        demo,
        &job.start,
        &job.end,
        job.orientations.0,
        job.orientations.1,
    )?;
    let via_step = feature_step(&template)?;
    let grid = via_grid_scaled(
        mode,
        &fp,
        &template.positions[via_step],
        job.opts.grid_per_axis,
        grid_scale,
    );
    let learned = Template::from_trajectory(&template)?;
    let tools = grid
        .iter()
        .map(|v| {
            tool_trajectory(
                mode,
                job.footprints,
                &learned,
                &job.start,
                &job.end,
                job.orientations,
                via_step,
                v,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let ik_opts = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&scene.chain, ik_opts)?;
    let seg_scene = SegmentScene {
        chain: &scene.chain,
        geometry: &scene.geometry,
        obstacles: &scene.obstacles,
        walls: &scene.walls,
        start: job.start,
        end: job.end,
    };
    let set = joint_set(
        &mut solver,
        &seg_scene,
        &tools,
        &job.orientations.0,
        job.q_start,
        Some(job.q_end),
        &job.opts.tool_links,
        &job.opts.danger_links,
    )?;
    let training = TrainingCounts {
        grid: grid.len(),
        kept: set.joint_trajectories.len(),
        ik_failures: set.ik_failures,
        tool_unsafe: set.tool_unsafe,
        danger_link_hits: set.danger_link_hits,
    };
    if set.joint_trajectories.len() < 2 {
        let mut m = ModePlan::excluded(
            mode,
            format!(
                "{name}: only {} of {} grid trajectories survive IK ({} failed) and the tool filter ({} unsafe); a ProMP needs at least 2",
                training.kept, training.grid, training.ik_failures, training.tool_unsafe
            ),
        );
        m.training = training;
        m.offline_s = clock.elapsed().as_secs_f64();
        return Ok(m);
    }
    // A training set whose trajectories nearly coincide leaves Σ_w numerically singular at the
    // default ε; the ridge is raised (×100, at most twice) before giving up on the mode.
    let mut promp = None;
    let mut last_error = None;
    for scale in [1.0, 1e2, 1e4] {
        let fit = FitOptions {
            basis: Basis::new(job.opts.n_basis, FitOptions::default().basis.overlap)?,
            cov_regularization: job.opts.cov_regularization * scale,
            noise_floor: job.opts.noise_floor,
            ..FitOptions::default()
        };
        match ProMp::fit(
            &set.joint_trajectories,
            scene
                .chain
                .dof_names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            &fit,
        ) {
            Ok(p) => {
                promp = Some(p);
                break;
            }
            Err(e @ Error::NotPositiveDefinite { .. }) => last_error = Some(e),
            Err(e) => return Err(e),
        }
    }
    let Some(promp) = promp else {
        return Err(last_error.unwrap_or_else(|| Error::invalid("ProMP fit", "failed")));
    };
    let n_steps = template.len();
    let task = TaskConstraints::with_tool_walls(scene.chain.clone(), &scene.walls)
        .with_clearance(scene.geometry.clone(), scene.obstacles.clone(), 0.0)?
        .with_start_end(job.start, job.end, n_steps);
    // The bands come from the refitted ProMP (μ*_t, σ*_t of (μ_w*, Σ_w*)); when the refit fails
    // (a Σ_w* without a Cholesky factor), from Optimisation 1's per-step μ*_t, σ*_t directly (the
    // same Optimisation 1, repeated), with q_t⁰ = μ*_t, and the refit's error is recorded.
    let (mu, sigma, optimization, feature_steps) =
        match optimize_promp_unverified(&promp, &task, &job.opts.algorithm1, &job.opts.refit) {
            Ok(opt) => {
                let m = opt.promp.marginals_at(n_steps);
                let mu = DMatrix::from_fn(n_steps, scene.chain.n_dofs(), |t, k| m.mu[t][k]);
                let sigma = DMatrix::from_fn(n_steps, scene.chain.n_dofs(), |t, k| m.sigma[t][k]);
                let (range_kept, time_s) = (opt.range_kept, opt.time_s);
                let (marginals, verification) = if job.opts.verify_modes {
                    let v = opt.verify(&task, &default_verify_options())?;
                    (v.marginals, Some(v.verification))
                } else {
                    (opt.marginals, None)
                };
                let summary =
                    summarize(&marginals, range_kept, time_s, None, verification.as_ref());
                (mu, sigma, summary, marginals.feature_steps)
            }
            Err(refit_error) => {
                let clock1 = Instant::now();
                let initial = initial_marginals(&promp)?;
                let sets = task.for_steps(&initial.mu, &initial.sigma)?;
                let constraints: Vec<StepConstraints<'_>> = sets
                    .iter()
                    .map(|s| StepConstraints::uniform(s as &dyn ConstraintSet, task.alpha))
                    .collect();
                let r = optimize_marginals(&initial, &constraints, &job.opts.algorithm1)
                    .map_err(|e| Error::NoSolution(format!("Algorithm 1: {e}")))?;
                let kept = range_kept(&initial, &r.marginals)?;
                let summary = summarize(
                    &r,
                    kept,
                    clock1.elapsed().as_secs_f64(),
                    Some(refit_error.to_string()),
                    None,
                );
                (
                    r.marginals.mu.clone(),
                    r.marginals.sigma.clone(),
                    summary,
                    r.feature_steps,
                )
            }
        };
    let hardware = scene.chain.limits();
    let n_dofs = scene.chain.n_dofs();
    let mut bands = vec![vec![[0.0; 2]; n_dofs]; n_steps];
    let mut initial = vec![vec![0.0; n_dofs]; n_steps];
    for t in 0..n_steps {
        for k in 0..n_dofs {
            let (mu, s) = (mu[(t, k)], sigma[(t, k)]);
            let (hw_lo, hw_hi) = hardware[k];
            let (mut lo, mut hi) = ((mu - 2.0 * s).max(hw_lo), (mu + 2.0 * s).min(hw_hi));
            if lo > hi {
                let c = mu.clamp(hw_lo, hw_hi);
                (lo, hi) = (c, c);
            }
            bands[t][k] = [lo, hi];
            initial[t][k] = mu.clamp(lo, hi);
        }
    }
    let (mean, std) = grid_gaussian(&grid);
    let mut m = ModePlan {
        mode,
        excluded: None,
        times_s: template.times_s.clone(),
        template_positions: template.positions.iter().map(xyz).collect(),
        template_orientations_wxyz: template
            .orientations
            .as_ref()
            .map(|o| o.iter().map(wxyz).collect())
            .unwrap_or_default(),
        via_step,
        grid: grid.iter().map(xyz).collect(),
        via_mean: xyz(&mean),
        via_std: xyz(&std),
        expected_cost: None,
        training,
        feature_steps,
        optimization,
        bounds: bands,
        initial_q: initial,
        sweep: Vec::new(),
        threshold: 0,
        separable: false,
        grid_false_accepts: 0,
        offline_s: 0.0,
        grid_scale,
    };
    // The sweep: every grid via-point executed as online, against the ground truth.
    let runtime = ModeRuntime::new(&m, n_dofs)?;
    for (tool, via) in tools.iter().zip(&grid) {
        let targets = ik_targets(tool, &job.orientations.0)?;
        let solved = bounded_ik(
            &mut solver,
            hardware,
            &targets,
            &runtime,
            job.q_start,
            job.q_end,
            None,
        )?;
        let (sn, q) = (solved.success_number, solved.q);
        let (clear, min_clearance_m, violation, cost) = match &q {
            Some(q) => {
                let c = seg_scene.check(&tool.times_s, q)?;
                let min = min_clearance_of(&c, &scene_links(&scene.geometry));
                let cost = c
                    .clear
                    .then(|| inverse_efficiency(&tool.positions, q))
                    .flatten();
                (c.clear, Some(min), c.violations.first().cloned(), cost)
            }
            None => (
                false,
                None,
                Some("no joint solution at some step, even within the hardware limits".into()),
                None,
            ),
        };
        m.sweep.push(SweepPoint {
            via: xyz(via),
            success_number: sn,
            executable: q.is_some(),
            clear,
            min_clearance_m,
            violation,
            cost,
        });
    }
    match choose_threshold(&m.sweep, m.feature_steps.len()) {
        Some((threshold, separable, false_accepts)) => {
            m.threshold = threshold;
            m.separable = separable;
            m.grid_false_accepts = false_accepts;
            let (mean, std, cost) = sampling_gaussian(&m.sweep, threshold, &std);
            m.via_mean = xyz(&mean);
            m.via_std = xyz(&std);
            m.expected_cost = cost;
        }
        None => {
            let executable = m.sweep.iter().filter(|p| p.executable).count();
            let worst = m
                .sweep
                .iter()
                .filter_map(|p| p.min_clearance_m)
                .fold(f64::INFINITY, f64::min);
            let first = m
                .sweep
                .iter()
                .find_map(|p| p.violation.clone())
                .unwrap_or_default();
            let mut e = ModePlan::excluded(
                mode,
                format!(
                    "{name}: none of the {} grid via-points gave a trajectory that passes the ground-truth check ({executable} had a joint solution at every step; smallest obstacle clearance {:.1} mm; e.g. {first})",
                    m.sweep.len(),
                    worst * 1e3
                ),
            );
            e.training = m.training;
            e.feature_steps = m.feature_steps;
            e.sweep = m.sweep;
            m = e;
        }
    }
    m.offline_s = clock.elapsed().as_secs_f64();
    Ok(m)
}

/// 1/η (method.md §8) of a tool path and its joint trajectory (T × n_dofs); `None` when η is
/// undefined (no motion).
fn inverse_efficiency(positions: &[Vector3<f64>], q: &DMatrix<f64>) -> Option<f64> {
    let rows: Vec<nalgebra::DVector<f64>> = q
        .row_iter()
        .map(|r| nalgebra::DVector::from_iterator(r.len(), r.iter().copied()))
        .collect();
    crate::metrics::energy_efficiency(positions, &rows)
        .ok()
        .filter(|eta| *eta > 0.0)
        .map(|eta| 1.0 / eta)
}

/// Floor of the sampling Gaussian's σ, as a share of the grid's σ on each axis the grid varies:
/// online via-points keep exploring around the sampling set.
pub const SAMPLING_STD_FLOOR: f64 = 0.25;

/// The sampling Gaussian of a mode from its sweep (our reading of the paper's N(μ_xyz, σ_xyz),
/// which the paper fits to the grid): the sampling set is the swept via-points that reach the
/// `threshold` and pass the ground-truth check, of which the better half by cost (1/η, at
/// least one point); μ and σ are its mean and spread, σ at least [`SAMPLING_STD_FLOOR`] ×
/// `grid_std`. Sampling where the grid's executions were safe and efficient, rather than over
/// the whole grid, cuts resamples and detours (a grid whose safe points are few otherwise spends
/// most online attempts on via-points the sweep already saw fail). Returns (μ, σ, the sampling
/// set's mean cost); the grid's own Gaussian when no swept point qualifies.
pub fn sampling_gaussian(
    sweep: &[SweepPoint],
    threshold: usize,
    grid_std: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, Option<f64>) {
    let mut good: Vec<(f64, Vector3<f64>)> = sweep
        .iter()
        .filter(|p| p.clear && p.executable && p.success_number >= threshold)
        .map(|p| {
            (
                p.cost.unwrap_or(f64::INFINITY),
                Vector3::new(p.via[0], p.via[1], p.via[2]),
            )
        })
        .collect();
    if good.is_empty() {
        let grid: Vec<Vector3<f64>> = sweep
            .iter()
            .map(|p| Vector3::new(p.via[0], p.via[1], p.via[2]))
            .collect();
        let (mean, std) = grid_gaussian(&grid);
        return (mean, std, None);
    }
    good.sort_by(|a, b| a.0.total_cmp(&b.0));
    good.truncate(good.len().div_ceil(2));
    let points: Vec<Vector3<f64>> = good.iter().map(|g| g.1).collect();
    let (mean, std) = grid_gaussian(&points);
    let std = std.zip_map(grid_std, |s, g| s.max(SAMPLING_STD_FLOOR * g));
    let cost = good.iter().map(|g| g.0).sum::<f64>() / good.len() as f64;
    (mean, std, cost.is_finite().then_some(cost))
}

fn scene_links(geometry: &RobotGeometry) -> Vec<String> {
    geometry.links.iter().map(|l| l.name.clone()).collect()
}

/// (threshold, separable, swept false accepts), or `None` when no swept point passed the check.
fn choose_threshold(sweep: &[SweepPoint], n_feature: usize) -> Option<(usize, bool, usize)> {
    let counts = |tau: usize| {
        sweep
            .iter()
            .filter(|p| p.executable && p.success_number >= tau)
            .fold((0usize, 0usize), |(tp, fp), p| {
                if p.clear { (tp + 1, fp) } else { (tp, fp + 1) }
            })
    };
    if counts(0).0 == 0 {
        return None;
    }
    let top = n_feature.max(sweep.iter().map(|p| p.success_number).max().unwrap_or(0));
    if let Some(tau) = (0..=top).find(|&t| {
        let (tp, fp) = counts(t);
        tp > 0 && fp == 0
    }) {
        return Some((tau, true, 0));
    }
    // Not separable: the threshold with the most successes minus failures (larger on ties).
    let best = (0..=top).filter(|&t| counts(t).0 > 0).max_by_key(|&t| {
        let (tp, fp) = counts(t);
        (tp as i64 - fp as i64, t)
    })?;
    Some((best, false, counts(best).1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(sn: usize, clear: bool) -> SweepPoint {
        SweepPoint {
            via: [0.0; 3],
            success_number: sn,
            executable: true,
            clear,
            min_clearance_m: Some(0.0),
            violation: None,
            cost: None,
        }
    }

    #[test]
    fn sampling_gaussian_fits_the_cheaper_half_of_the_safe_sweep() {
        let at = |y: f64, clear: bool, sn: usize, cost: Option<f64>| SweepPoint {
            via: [0.4, y, 0.1],
            cost,
            ..point(sn, clear)
        };
        let sweep = [
            at(0.0, true, 3, Some(2.0)),
            at(0.1, true, 3, Some(3.0)),
            at(0.2, true, 3, Some(9.0)),
            at(0.3, true, 3, Some(8.0)),
            at(0.4, false, 3, None),
            at(0.5, true, 1, Some(1.0)),
        ];
        let grid_std = Vector3::new(0.0, 0.2, 0.0);
        let (mean, std, cost) = sampling_gaussian(&sweep, 2, &grid_std);
        // Safe and at the threshold: y 0, 0.1, 0.2, 0.3; the cheaper half: y 0 and 0.1.
        assert!((mean.y - 0.05).abs() < 1e-12, "{mean:?}");
        assert!((std.y - 0.05).abs() < 1e-12 && std.x == 0.0 && std.z == 0.0);
        assert!((cost.unwrap() - 2.5).abs() < 1e-12);
        // One point: σ is the floor on the varied axis.
        let (mean, std, _) = sampling_gaussian(&sweep[..1], 2, &grid_std);
        assert!(mean.y.abs() < 1e-12 && (std.y - SAMPLING_STD_FLOOR * 0.2).abs() < 1e-12);
        // Nothing safe: the grid's Gaussian and no cost.
        let (mean, _, cost) = sampling_gaussian(&sweep[4..5], 2, &grid_std);
        assert!((mean.y - 0.4).abs() < 1e-12 && cost.is_none());
    }

    #[test]
    fn threshold_separates_success_from_failure() {
        let sweep = [
            point(1, false),
            point(2, false),
            point(3, true),
            point(5, true),
        ];
        assert_eq!(choose_threshold(&sweep, 5), Some((3, true, 0)));
        let mixed = [
            point(2, true),
            point(4, false),
            point(4, true),
            point(5, true),
        ];
        assert_eq!(choose_threshold(&mixed, 5), Some((5, true, 0)));
        let inseparable = [point(5, false), point(5, true), point(5, true)];
        assert_eq!(choose_threshold(&inseparable, 5), Some((5, false, 1)));
        assert_eq!(choose_threshold(&[point(3, false)], 5), None);
    }
}
