//! Trajectory IK for the training sets and the ground-truth filter of their tool links
//! (paper §3.1 "Jacobian IK to obtain all feasible joint sets", method.md §7).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_t^(i) | [`JointSet::joint_trajectories`] | IK of tool trajectory i (rad), T × n_dofs |
//! | q_start, q_end | `initial`, `end_anchor` | configurations every trajectory of a set starts and ends near |

use crate::Result;
use crate::check::{CheckReport, CheckScene, CheckSettings, check_trajectory};
use crate::demo::Trajectory;
use crate::robot::{IkReport, IkSolver, IkTarget};
use crate::trajectory::JointTrajectory;
use nalgebra::{DMatrix, UnitQuaternion};

/// IK targets (tool poses) of a tool trajectory; steps without an orientation get `fallback`.
///
/// # Errors
/// [`crate::Error::NotFinite`] / [`crate::Error::InvalidInput`] for a non-finite position or a
/// non-unit quaternion.
pub fn ik_targets(tool: &Trajectory, fallback: &UnitQuaternion<f64>) -> Result<Vec<IkTarget>> {
    tool.positions
        .iter()
        .enumerate()
        .map(|(t, p)| {
            let o = tool.orientations.as_ref().map_or(*fallback, |o| o[t]);
            IkTarget::pose_wxyz([p.x, p.y, p.z], [o.w, o.i, o.j, o.k])
        })
        .collect()
}

/// Trajectory IK that also agrees at the end: a forward pass warm-started from `initial`; with an
/// `end_anchor`, also a backward pass from it, and every step is then re-solved from the blend
/// (1 − w_t) q_fwd + w_t q_bwd, w_t = smoothstep(t / (T − 1)). A 7-dof arm drifts in its null
/// space along different paths, so forward passes alone end in different joint configurations
/// at the same end pose; the per-joint-independent moment matching would read that spread as a
/// violated end waypoint. Returns `None` when some step does not converge, else the T × n_dofs
/// solution with its largest position and rotation errors.
///
/// # Errors
/// Those of [`IkSolver::solve_trajectory`] (bad targets or initial values).
pub fn two_sided_ik(
    solver: &mut IkSolver<'_>,
    targets: &[IkTarget],
    initial: &[f64],
    end_anchor: Option<&[f64]>,
) -> Result<Option<(DMatrix<f64>, f64, f64)>> {
    let n = targets.len();
    let forward = solver.solve_trajectory(targets, initial)?;
    if !forward.all_converged() {
        return Ok(None);
    }
    let n_dofs = initial.len();
    let errors = |steps: &[IkReport]| {
        steps.iter().fold((0.0_f64, 0.0_f64), |(p, r), s| {
            (p.max(s.position_error_m), r.max(s.rotation_error_rad))
        })
    };
    let Some(anchor) = end_anchor else {
        let (p, r) = errors(&forward.steps);
        let q = DMatrix::from_fn(n, n_dofs, |t, k| forward.steps[t].q[k]);
        return Ok(Some((q, p, r)));
    };
    let reversed: Vec<IkTarget> = targets.iter().rev().cloned().collect();
    let backward = solver.solve_trajectory(&reversed, anchor)?;
    if !backward.all_converged() {
        return Ok(None);
    }
    let mut steps = Vec::with_capacity(n);
    let mut guess = vec![0.0; n_dofs];
    for (t, target) in targets.iter().enumerate() {
        let s = t as f64 / (n - 1).max(1) as f64;
        let w = s * s * (3.0 - 2.0 * s);
        let (qf, qb) = (&forward.steps[t].q, &backward.steps[n - 1 - t].q);
        for k in 0..n_dofs {
            guess[k] = (1.0 - w) * qf[k] + w * qb[k];
        }
        let r = solver.solve(target, &guess)?;
        if !r.converged() {
            return Ok(None);
        }
        steps.push(r);
    }
    let (p, r) = errors(&steps);
    let q = DMatrix::from_fn(n, n_dofs, |t, k| steps[t].q[k]);
    Ok(Some((q, p, r)))
}

/// What a segment's trajectory is checked against: the ground-truth check's scene, with the
/// segment's local start and end (m).
pub type SegmentScene<'a> = CheckScene<'a>;

impl SegmentScene<'_> {
    /// The ground-truth check (method.md §7, default settings) of a T × n_dofs joint trajectory
    /// with the step times `times_s`.
    ///
    /// # Errors
    /// Those of [`check_trajectory`] and [`JointTrajectory::new`] (shapes, NaN).
    pub fn check(&self, times_s: &[f64], q: &DMatrix<f64>) -> Result<CheckReport> {
        let trajectory = JointTrajectory::new(times_s.to_vec(), q.clone())?;
        check_trajectory(self, &trajectory, &CheckSettings::default())
    }
}

/// Minimum clearance of the pairs of a check report whose link is one of `links` (m; +∞ when
/// none).
pub fn min_clearance_of(check: &CheckReport, links: &[String]) -> f64 {
    check
        .obstacle_clearances
        .iter()
        .filter(|p| {
            links
                .iter()
                .any(|n| p.label.starts_with(n.as_str()) && p.label[n.len()..].starts_with('/'))
        })
        .map(|p| p.min_clearance_m)
        .fold(f64::INFINITY, f64::min)
}

/// The joint trajectories of a set of tool trajectories (paper §3.1): IK of each, dropping those
/// whose IK fails or whose tool links touch an obstacle (the paper's sets are collision-free for
/// the tool).
#[derive(Debug, Clone, Default)]
pub struct JointSet {
    /// Indices (into the input) of the kept tool trajectories.
    pub kept: Vec<usize>,
    /// Their joint trajectories, T × n_dofs each.
    pub joint_trajectories: Vec<DMatrix<f64>>,
    /// Trajectories dropped because IK failed at some step.
    pub ik_failures: usize,
    /// Trajectories dropped because a tool link touches an obstacle.
    pub tool_unsafe: usize,
    /// Kept trajectories on which one of the `danger_links` hits an obstacle.
    pub danger_link_hits: usize,
    /// Largest IK position error over the kept trajectories (m).
    pub ik_max_position_error_m: f64,
    /// Largest IK rotation error over the kept trajectories (rad).
    pub ik_max_rotation_error_rad: f64,
}

/// Builds the [`JointSet`] of `tools` on `scene`. Warm start: with `end_anchor = None`, the first
/// trajectory starts from `initial` and every later one from the first one's start solution,
/// pulled towards its end solution (see [`two_sided_ik`]); with an anchor, every trajectory
/// starts from `initial` and is pulled towards the anchor. Either way all trajectories lie on one
/// IK branch and share their end configurations.
///
/// # Errors
/// Those of IK and of the check.
#[allow(clippy::too_many_arguments)]
pub fn joint_set(
    solver: &mut IkSolver<'_>,
    scene: &SegmentScene<'_>,
    tools: &[Trajectory],
    orientation: &UnitQuaternion<f64>,
    initial: &[f64],
    end_anchor: Option<&[f64]>,
    tool_links: &[String],
    danger_links: &[String],
) -> Result<JointSet> {
    let mut set = JointSet::default();
    let mut initial = initial.to_vec();
    let fixed_anchor = end_anchor.is_some();
    let mut end_anchor: Option<Vec<f64>> = end_anchor.map(<[f64]>::to_vec);
    for (i, tool) in tools.iter().enumerate() {
        let targets = ik_targets(tool, orientation)?;
        let Some((q, pos_err, rot_err)) =
            two_sided_ik(solver, &targets, &initial, end_anchor.as_deref())?
        else {
            set.ik_failures += 1;
            continue;
        };
        let check = scene.check(&tool.times_s, &q)?;
        if min_clearance_of(&check, tool_links) < 0.0 {
            set.tool_unsafe += 1;
            continue;
        }
        if min_clearance_of(&check, danger_links) < 0.0 {
            set.danger_link_hits += 1;
        }
        set.ik_max_position_error_m = set.ik_max_position_error_m.max(pos_err);
        set.ik_max_rotation_error_rad = set.ik_max_rotation_error_rad.max(rot_err);
        if set.joint_trajectories.is_empty() && !fixed_anchor {
            initial = q.row(0).iter().copied().collect();
            end_anchor = Some(q.row(q.nrows() - 1).iter().copied().collect());
        }
        set.joint_trajectories.push(q);
        set.kept.push(i);
    }
    Ok(set)
}
