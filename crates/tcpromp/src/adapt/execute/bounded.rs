//! The bounded IK of one attempt (the online stage and the offline sweep): a mode's runtime
//! form and the per-step IK within its bands, carried by the previous step's null-space offset.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (μ*_t ± 2σ*_t) ∩ limits | `ModeRuntime::bands` | per-step IK band |
//! | q⁰_t | `ModeRuntime::initial` | per-step initial value Ψ_tᵀ μ_w* |
//! | success number | `BoundedIk::success_number` | feature steps whose bounded IK converged |
//! | decay | [`CONTINUITY_DECAY`] | share of the previous step's offset the next guess keeps |

use crate::adapt::plan::ModePlan;
use crate::demo::Mode;
use crate::generalize::Template;
use crate::robot::{IkSolver, IkTarget};
use crate::{Error, Result};
use nalgebra::{DMatrix, Vector3};

/// A usable mode, ready for execution.
pub(crate) struct ModeRuntime {
    pub(crate) mode: Mode,
    pub(super) template: Option<Template>,
    pub(super) via_step: usize,
    pub(super) mean: Vector3<f64>,
    pub(super) std: Vector3<f64>,
    pub(super) bands: Vec<Vec<(f64, f64)>>,
    pub(super) initial: Vec<Vec<f64>>,
    pub(super) feature: Vec<bool>,
    /// Per step t: feature steps among the inner steps t..T−1 (what bounded IK can still add).
    pub(super) feature_ahead: Vec<usize>,
    pub(super) threshold: usize,
    /// Whether the threshold separated the sweep's successes from its failures.
    pub(super) separable: bool,
    pub(super) n_feature: usize,
    /// The plan's expected 1/η of the mode ([`ModePlan::expected_cost`]; +∞ when unknown).
    pub(super) cost: f64,
}

impl ModeRuntime {
    /// The runtime form of a (non-excluded) mode plan.
    pub(crate) fn new(m: &ModePlan, n_dofs: usize) -> Result<Self> {
        let n = m.times_s.len();
        let template = if m.template_positions.is_empty() {
            None
        } else {
            Some(Template::from_trajectory(&m.template()?)?)
        };
        let mut feature = vec![false; n];
        for &t in &m.feature_steps {
            if t < n {
                feature[t] = true;
            }
        }
        let mut feature_ahead = vec![0; n + 1];
        for t in (1..n.saturating_sub(1)).rev() {
            feature_ahead[t] = feature_ahead[t + 1] + usize::from(feature[t]);
        }
        if m.bounds.iter().any(|b| b.len() != n_dofs) {
            return Err(Error::invalid("plan bounds", "rows need n_dofs bands"));
        }
        let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
        Ok(ModeRuntime {
            mode: m.mode,
            template,
            via_step: m.via_step,
            mean: v(m.via_mean),
            std: v(m.via_std),
            bands: m
                .bounds
                .iter()
                .map(|r| r.iter().map(|b| (b[0], b[1])).collect())
                .collect(),
            initial: m.initial_q.clone(),
            feature,
            feature_ahead,
            threshold: m.threshold,
            separable: m.separable,
            n_feature: m.feature_steps.len(),
            cost: m.expected_cost.unwrap_or(f64::INFINITY),
        })
    }
}

/// Iteration budget of one online bounded IK solve (and of its hardware-limit fallback). A
/// warm-started solve that converges needs 1–3 iterations (three_obstacles, 100 executions:
/// 7 844 of 7 847 converged banded solves within 8, the slowest 16), while one that cannot
/// converge within the band spends 5–57 before it stalls, 85 % of all online IK iterations. The
/// offline sweep keeps the full budget of 200, so an online success number is at most the
/// sweep's for the same via-point (the threshold stays conservative).
pub const ONLINE_IK_ITERATIONS: usize = 10;

/// [`IkOptions::held_stop`](crate::robot::IkOptions::held_stop) of the online banded solves: a
/// solve ends at the first step that a band bound held and that removed less than a tenth of
/// its score while it is still over ten tolerances away. On three_obstacles (20 executions,
/// 3 723 solves) the banded solves that failed spent 68 % of all online IK iterations, mostly
/// on such a plateau (scores 10²–10⁴ tolerances after one or two steps, 4–6 dofs frozen),
/// while every banded solve that converged (1 502, in 1–4 iterations) kept at most 5.7 % of its
/// score at each step a bound held. The fallback to the hardware limits and the
/// offline sweep run without it, so an online success number is at most the sweep's (the
/// threshold stays conservative).
pub const ONLINE_HELD_STOP: f64 = 0.9;

/// Share of the previous step's offset from its initial value that the next step's IK guess
/// keeps (the bounded IK of every online attempt and of the sweep; module documentation).
pub const CONTINUITY_DECAY: f64 = 0.8;

/// The outcome of [`bounded_ik`].
pub(crate) struct BoundedIk {
    /// Feature steps whose bounded IK converged (counted up to where the solve stopped).
    pub(crate) success_number: usize,
    /// The T × n_dofs solution; `None` when some step has no solution even within the hardware
    /// limits, or when the solve gave up.
    pub(crate) q: Option<DMatrix<f64>>,
    /// The solve stopped early: even if every feature step still ahead converged, the success
    /// number would stay below the `give_up_below` threshold.
    pub(crate) gave_up: bool,
}

/// What only the online stage applies to [`bounded_ik`] (the offline sweep passes `None`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Online {
    /// The attempt's threshold: the solve stops once its success number cannot reach it.
    pub(crate) give_up_below: usize,
    /// The banded solves' [`IkOptions::held_stop`](crate::robot::IkOptions::held_stop) (the
    /// fallbacks to the hardware limits run without).
    pub(crate) held_stop: f64,
}

/// Bounded IK of one tool trajectory with a mode's bands and initial values; the first and last
/// rows are `q_start` and `q_end`. With `online` and its `give_up_below` threshold the solve stops as
/// soon as the success number can no longer reach `threshold` (the online stage rejects such
/// an attempt whatever its remaining steps give, so its outcome is the same); the offline sweep
/// passes `None` and always solves every step.
pub(crate) fn bounded_ik(
    solver: &mut IkSolver<'_>,
    hardware: &[(f64, f64)],
    targets: &[IkTarget],
    mode: &ModeRuntime,
    q_start: &[f64],
    q_end: &[f64],
    online: Option<Online>,
) -> Result<BoundedIk> {
    let give_up_below = online.map(|o| o.give_up_below);
    let n = targets.len();
    let n_dofs = q_start.len();
    if mode.bands.len() != n || mode.initial.len() != n || mode.feature_ahead.len() != n + 1 {
        return Err(Error::DimensionMismatch {
            what: "plan bands (steps)".into(),
            expected: n,
            found: mode.bands.len(),
        });
    }
    let within = |t: usize, qv: &[f64]| {
        mode.bands[t]
            .iter()
            .zip(qv)
            .all(|(&(lo, hi), &v)| v >= lo - 1e-12 && v <= hi + 1e-12)
    };
    let mut success = 0;
    for (t, pinned) in [(0, q_start), (n - 1, q_end)] {
        if mode.feature[t] && within(t, pinned) {
            success += 1;
        }
    }
    let out_of_reach = |success: usize, t: usize| {
        give_up_below.is_some_and(|tau| success + mode.feature_ahead[t] < tau)
    };
    let gave_up = |success_number| BoundedIk {
        success_number,
        q: None,
        gave_up: true,
    };
    if out_of_reach(success, 1) {
        return Ok(gave_up(success));
    }
    let mut q = DMatrix::zeros(n, n_dofs);
    q.row_mut(0).copy_from_slice(q_start);
    q.row_mut(n - 1).copy_from_slice(q_end);
    let mut prev = q_start.to_vec();
    let mut guess = vec![0.0; n_dofs];
    for (t, target) in targets.iter().enumerate().take(n - 1).skip(1) {
        solver.set_bounds(&mode.bands[t])?;
        solver.set_held_stop(online.map(|o| o.held_stop))?;
        // The initial value q⁰_t plus the previous step's offset from q⁰_{t−1}, shrunk by
        // CONTINUITY_DECAY: the solution stays on the previous step's side of the null space
        // (no jump where the pinned boundary configuration is not the plan's q⁰), and the
        // offset fades towards the plan's initial values along the segment.
        for k in 0..n_dofs {
            let offset = prev[k] - mode.initial[t - 1][k];
            guess[k] = mode.initial[t][k] + CONTINUITY_DECAY * offset;
        }
        let r = solver.solve(target, &guess)?;
        let r = if r.converged() {
            if mode.feature[t] {
                success += 1;
            }
            r
        } else {
            if out_of_reach(success, t + 1) {
                return Ok(gave_up(success));
            }
            solver.set_bounds(hardware)?;
            solver.set_held_stop(None)?;
            let r = solver.solve(target, &prev)?;
            if !r.converged() {
                return Ok(BoundedIk {
                    success_number: success,
                    q: None,
                    gave_up: false,
                });
            }
            r
        };
        q.row_mut(t).copy_from_slice(&r.q);
        prev.copy_from_slice(&r.q);
    }
    Ok(BoundedIk {
        success_number: success,
        q: Some(q),
        gave_up: false,
    })
}
