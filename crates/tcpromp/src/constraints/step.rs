//! All constraints of one step, evaluated together: the [`ConstraintSet`] Algorithm 1 optimises.
//!
//! One evaluation (method.md §5):
//! 1. joint ranges directly from (μ, σ);
//! 2. forward kinematics once at every moment-matching point, shared by every Cartesian
//!    constraint (waypoints, walls) and the clearance model (repellers);
//! 3. E and V of every constraint's c over the points, then F and ∂F/∂E, ∂F/∂V; a repeller
//!    with the mean guard ([`Repellers::mean_guard`], off by default) also its clearance c(μ)
//!    at the mean configuration (one more forward kinematics and clearance pass, `guard.rs`),
//!    and F = min(F_S, F_μ) — a departure from the paper's corner-only estimate (method.md §5),
//!    measured in BENCHMARKS.md (Session 11 `t4c2`);
//! 4. gradients — only for constraints whose ∂F/∂E and ∂F/∂V are not both exactly zero (a
//!    density that underflowed to 0 makes the whole gradient exactly 0, so skipping it is exact,
//!    not an approximation): ∂F/∂θ = Σ_s w_s (∂F/∂E + 2 ∂F/∂V (c_s − E)) ∇_q c_s · ∂q_s/∂θ.
//!
//! Every fast path computes what `evaluate_reference` (the tests' oracle) computes: work is
//! shared only where its inputs are bit-identical (link poses that repeat over the 2^D corners,
//! a pair's gradient terms at the points where its witness repeats). Probabilities and the
//! gradients of ranges, waypoints and walls are bit-identical to it (the same terms added in
//! the same order); a periodic repeller's gradient sums its P distinct terms once and scales by
//! np / P, within `prec::PERIODIC_SUM_ROUNDING` of the reference's np-term sum. Values only use the witness model as the gradient path does, so
//! their probabilities are bit for bit the gradient path's (and within
//! `prec::VALUES_ONLY_ROUNDING` of the reference's values-only path through the plain model,
//! which moves capsules by a rotation matrix). The passes are separate, non-inlined functions so that a profiler
//! (callgrind) attributes the instructions per pass.
//!
//! Files: this one holds [`StepConstraints`], its construction and the [`ConstraintSet`] impl;
//! `passes.rs` pass 1 (joint ranges, corner FK, values, probabilities), `guard.rs` the mean
//! guard, `gradients.rs` pass 2,
//! `lanes.rs` the SIMD-width helpers, `reference.rs` the oracle and `tests.rs` (both tests only).

use super::kinds::{
    JointRange, LOG_FORM_BELOW, MomentProbability, Repellers, VirtualWall, Waypoint, Witness,
    WitnessClearance, WitnessQuery, gamma_at_most, joint_range_log_probability,
    joint_range_probability, normal_at_least, normal_at_most,
};
use super::moment::{MomentPoints, MomentSet};
use super::{ConstraintSet, Evaluation};
use crate::robot::{Chain, JointKind, Kinematics};
use crate::{Error, Result};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use std::cell::RefCell;
use std::sync::Arc;

/// The chance constraints of one step.
#[derive(Debug, Clone)]
pub struct StepConstraints {
    chain: Arc<Chain>,
    points: MomentPoints,
    joint_ranges: Vec<JointRange>,
    waypoints: Vec<Waypoint>,
    walls: Vec<VirtualWall>,
    repellers: Option<Repellers>,
    template: Kinematics,
    /// The points are the 2^D corners (forward kinematics then shares prefixes, see `corner_fk`).
    corners: bool,
    /// Joint index (into `Chain::joints`) of every dof.
    dof_joint: Vec<usize>,
    /// For a witness model that names each pair's frame: for pair i and point s
    /// (`i · n_points + s`), the first point whose offsets agree bit for bit with s's on every
    /// dof that moves the pair's frame, so the pair's value and witness there are identical
    /// (forward kinematics is deterministic). Empty otherwise.
    pair_reps: Vec<usize>,
    /// For pair i, the period P with `pair_reps[i · n_points + s] = s mod P` at every point s
    /// (the corner set: P = 2^k for a pair moved by the first k dofs), or 0 when the pair's
    /// points do not repeat that way or the periodic gradient (`periodic_pair_gradient`) does
    /// not apply (a prismatic or unsorted chain, more than [`LANES`] dofs, unequal weights).
    /// Such a pair's value and witness are stored only at its first P points.
    pair_period: Vec<usize>,
    /// Whether pair i's value and witness are computed at point s (`s · n_pairs + i`): at a
    /// periodic pair's first P points, at a non-periodic pair's representatives. Empty when
    /// `pair_reps` is.
    pair_needed: Vec<bool>,
    /// 1/m₂ of the point set ([`MomentPoints::offset_second_moment`]): the repellers' mean
    /// guard scales V by it to the linear variance (`guard.rs`).
    linear_variance_scale: f64,
}

/// Reused per-thread buffers of one evaluation.
#[derive(Default)]
struct Scratch {
    kins: Vec<Kinematics>,
    q: Vec<f64>,
    /// c_j at every point, row-major `n_cartesian × n_points`.
    values: Vec<f64>,
    clearance: Vec<f64>,
    clearance_grad: Vec<f64>,
    /// The partials each Cartesian constraint's gradient is assembled from: (∂F/∂E, ∂F/∂V), or
    /// (∂ln F/∂E, ∂ln F/∂V) where `log_rows` says so (`with_gradient_partials`).
    partials: Vec<MomentProbability>,
    /// Whether each Cartesian constraint's gradient is assembled in log form.
    log_rows: Vec<bool>,
    moments: Vec<(f64, f64)>,
    /// Witness of every (point, pair), row-major `n_points × n_pairs`.
    witnesses: Vec<Witness>,
    /// The two corner motions of every dof: rotations (revolute) or displacements (prismatic).
    corner_rot: Vec<[UnitQuaternion<f64>; 2]>,
    corner_shift: Vec<[f64; 2]>,
    /// Gradient accumulators of one constraint: ∂F/∂μ then ∂F/∂log σ (2 · n_dofs).
    acc: Vec<f64>,
    /// Jacobian columns of one frame origin at every point, row-major `n_points × n_dofs`.
    point_jac: Vec<Vector3<f64>>,
    /// o_k × a_k of every dof at every point, row-major `n_points × n_dofs`.
    origin_x_axis: Vec<Vector3<f64>>,
    /// One pair's gradient terms (∂/∂μ, ∂/∂log σ) at every point, `n_points × n_dofs`.
    terms: Vec<(f64, f64)>,
    /// `point_jac` and the offsets by lane, every point.
    jac_lanes: Vec<JacobianLanes>,
    /// Axes, o_k × a_k and offsets at the first points, by lane (zero past the chain's dofs).
    dof_lanes: Vec<DofLanes>,
    /// One periodic pair's gradient terms at its first P points, all lanes.
    lane_terms: Vec<([f64; LANES], [f64; LANES])>,
    /// Forward kinematics at the mean configuration μ (the mean guard, `guard.rs`).
    center_kin: Option<Kinematics>,
    /// c_i(μ) of every pair.
    center_values: Vec<f64>,
    /// The witness of every pair at μ.
    center_witnesses: Vec<Witness>,
    /// ∂c_i/∂q at μ, row-major `n_pairs × n_dofs` (with gradients only).
    center_grad: Vec<f64>,
    /// Per pair, ∂F/∂c(μ) (∂ln F in a log-form row): 0 where F_S is the pair's estimate.
    center_partials: Vec<f64>,
}

/// The counts of one step's set: dofs D, points, joint ranges, waypoints, walls, repeller pairs.
#[derive(Debug, Clone, Copy)]
struct Sizes {
    nd: usize,
    np: usize,
    nr: usize,
    nw: usize,
    nwall: usize,
    n_pairs: usize,
}

/// Writes one constraint's gradient row, ∂F/∂μ (`gm`) and ∂F/∂log σ (`gl`), at `row` of `out`.
fn store_row(out: &mut Evaluation, row: usize, gm: &[f64], gl: &[f64]) {
    out.grad_mu[row..row + gm.len()].copy_from_slice(gm);
    out.grad_log_sigma[row..row + gl.len()].copy_from_slice(gl);
}

/// Whether a constraint's gradient can be non-zero: a density that underflowed to 0 makes both
/// partials exactly 0, and then the whole gradient is exactly 0.
fn active(p: &MomentProbability) -> bool {
    p.d_mean != 0.0 || p.d_var != 0.0
}

/// `p` with the partials its gradient is assembled from in `d_mean`, `d_var`
/// ([`MomentProbability::gradient_partials`]), and whether they are the log form's.
fn with_gradient_partials(p: MomentProbability) -> (MomentProbability, bool) {
    let (d_mean, d_var) = p.gradient_partials();
    (MomentProbability { d_mean, d_var, ..p }, p.uses_log_form())
}

/// Completes the Cartesian rows (after the `nr` joint ranges, `n_dofs` = `nd`) of an
/// evaluation whose gradient passes wrote ∂ln F for the rows in `log_rows` and ∂F for the
/// others: ∂F = F·∂ln F for the former, ∂ln F = ∂F/F for the latter (0 where F = 0 without a
/// log form: a certain violation, no gradient either way).
fn finish_log_form(out: &mut Evaluation, log_rows: &[bool], nr: usize, nd: usize) {
    for (c, &log) in log_rows.iter().enumerate() {
        let j = nr + c;
        let f = out.probabilities[j];
        let rows = (j * nd)..((j + 1) * nd);
        for i in rows {
            let (g, l) = (out.grad_mu[i], out.grad_log_sigma[i]);
            if log {
                out.log_grad_mu[i] = g;
                out.log_grad_log_sigma[i] = l;
                out.grad_mu[i] = f * g;
                out.grad_log_sigma[i] = f * l;
            } else if f > 0.0 {
                out.log_grad_mu[i] = g / f;
                out.log_grad_log_sigma[i] = l / f;
            }
        }
    }
}

mod gradients;
mod guard;
mod lanes;
mod passes;
#[cfg(test)]
mod reference;

use lanes::{
    DofLanes, JacobianLanes, LANES, PairTerms, directional_lanes, pair_periods,
    pair_representatives, periodic_pair_gradient,
};

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

impl StepConstraints {
    /// The constraints of one step.
    ///
    /// Constraint order (the index j of [`Evaluation`]): joint ranges, waypoints, walls, then
    /// one repeller per pair of the clearance model.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a dof or frame out of range, a non-finite target or wall,
    /// a non-positive waypoint tolerance, crossed joint bounds, or a bad moment set.
    pub fn new(
        chain: Arc<Chain>,
        set: MomentSet,
        joint_ranges: Vec<JointRange>,
        waypoints: Vec<Waypoint>,
        walls: Vec<VirtualWall>,
        repellers: Option<Repellers>,
    ) -> Result<Self> {
        let n = chain.n_dofs();
        let points = set.points(n)?;
        for r in &joint_ranges {
            if r.dof >= n {
                return Err(Error::invalid(
                    "joint range",
                    format!("dof {} but the robot has {n}", r.dof),
                ));
            }
            if r.lower.is_nan() || r.upper.is_nan() || r.lower >= r.upper {
                return Err(Error::invalid(
                    format!("joint range of {}", chain.dof_names()[r.dof]),
                    format!("[{}, {}] is empty", r.lower, r.upper),
                ));
            }
        }
        for w in &waypoints {
            if w.frame >= chain.n_frames() {
                return Err(Error::invalid(
                    "waypoint frame",
                    format!("{} out of range", w.frame),
                ));
            }
            crate::error::ensure_finite("waypoint target", w.target.as_slice())?;
            if !(w.tolerance_m > 0.0 && w.tolerance_m.is_finite()) {
                return Err(Error::invalid(
                    "waypoint tolerance",
                    format!("{} m must be > 0", w.tolerance_m),
                ));
            }
        }
        for w in &walls {
            if w.frame >= chain.n_frames() {
                return Err(Error::invalid(
                    "wall frame",
                    format!("{} out of range", w.frame),
                ));
            }
            crate::error::ensure_finite("wall normal", w.wall.normal.as_slice())?;
            crate::error::ensure_finite("wall offset", &[w.wall.offset])?;
            if (w.wall.normal.norm() - 1.0).abs() > 1e-9 {
                return Err(Error::invalid("wall normal", "must have unit length"));
            }
        }
        if let Some(r) = &repellers {
            crate::error::ensure_finite("repeller margin", &[r.margin])?;
        }
        let template = Kinematics::new(&chain);
        let dof_joint = chain
            .joints()
            .iter()
            .enumerate()
            .filter(|(_, j)| j.kind != JointKind::Fixed)
            .map(|(i, _)| i)
            .collect();
        let pair_reps = repellers
            .as_ref()
            .and_then(|r| r.witness_model())
            .map_or_else(Vec::new, |m| pair_representatives(m, &points, &template));
        let pair_period = pair_periods(&pair_reps, &points, &template);
        let np = points.n_points();
        let n_pairs = pair_period.len();
        let pair_needed = (0..np * n_pairs)
            .map(|j| {
                let (s, i) = (j / n_pairs, j % n_pairs);
                match pair_period[i] {
                    0 => pair_reps[i * np + s] == s,
                    period => s < period,
                }
            })
            .collect();
        let linear_variance_scale = 1.0 / points.offset_second_moment();
        Ok(StepConstraints {
            linear_variance_scale,
            chain,
            points,
            joint_ranges,
            waypoints,
            walls,
            repellers,
            template,
            corners: set == MomentSet::Corners,
            dof_joint,
            pair_reps,
            pair_period,
            pair_needed,
        })
    }

    /// The robot.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }
    /// The moment-matching points.
    pub fn points(&self) -> &MomentPoints {
        &self.points
    }
    /// The joint ranges.
    pub fn joint_ranges(&self) -> &[JointRange] {
        &self.joint_ranges
    }
    /// The waypoints.
    pub fn waypoints(&self) -> &[Waypoint] {
        &self.waypoints
    }
    /// The walls.
    pub fn walls(&self) -> &[VirtualWall] {
        &self.walls
    }
    /// The repellers.
    pub fn repellers(&self) -> Option<&Repellers> {
        self.repellers.as_ref()
    }

    fn n_pairs(&self) -> usize {
        self.repellers.as_ref().map_or(0, |r| r.n_pairs())
    }

    /// The counts every pass reads.
    fn sizes(&self) -> Sizes {
        Sizes {
            nd: self.chain.n_dofs(),
            np: self.points.n_points(),
            nr: self.joint_ranges.len(),
            nw: self.waypoints.len(),
            nwall: self.walls.len(),
            n_pairs: self.n_pairs(),
        }
    }

    fn n_cartesian(&self) -> usize {
        self.waypoints.len() + self.walls.len() + self.n_pairs()
    }

    /// Whether each constraint holds at one configuration (for the Monte-Carlo check);
    /// `kin` receives the forward kinematics of `q`.
    pub fn holds_at(
        &self,
        q: &[f64],
        kin: &mut Kinematics,
        clearance: &mut Vec<f64>,
        out: &mut [bool],
    ) {
        let mut j = 0;
        for r in &self.joint_ranges {
            out[j] = r.lower < q[r.dof] && q[r.dof] < r.upper;
            j += 1;
        }
        if self.n_cartesian() == 0 {
            return;
        }
        self.chain.fk_into(q, kin);
        for w in &self.waypoints {
            let p = kin.frames[w.frame].translation.vector;
            out[j] = (p - w.target).norm_squared() <= w.tolerance_m * w.tolerance_m;
            j += 1;
        }
        for w in &self.walls {
            let p = kin.frames[w.frame].translation.vector;
            out[j] = w.wall.normal.dot(&p) <= w.wall.offset;
            j += 1;
        }
        if let Some(r) = &self.repellers {
            clearance.resize(r.n_pairs(), 0.0);
            r.clearances(kin, clearance, None);
            for c in clearance.iter() {
                out[j] = *c >= r.margin;
                j += 1;
            }
        }
    }
}

impl ConstraintSet for StepConstraints {
    fn n_dofs(&self) -> usize {
        self.chain.n_dofs()
    }

    fn n_constraints(&self) -> usize {
        self.joint_ranges.len() + self.n_cartesian()
    }

    fn label(&self, j: usize) -> String {
        let nr = self.joint_ranges.len();
        let nw = self.waypoints.len();
        let nwall = self.walls.len();
        let frame = |f: usize| self.chain.frame_names()[f].clone();
        if j < nr {
            format!(
                "joint_range {}",
                self.chain.dof_names()[self.joint_ranges[j].dof]
            )
        } else if j < nr + nw {
            format!(
                "waypoint {} ({})",
                j - nr,
                frame(self.waypoints[j - nr].frame)
            )
        } else if j < nr + nw + nwall {
            format!(
                "wall {} ({})",
                j - nr - nw,
                frame(self.walls[j - nr - nw].frame)
            )
        } else {
            let i = j - nr - nw - nwall;
            let name = self
                .repellers
                .as_ref()
                .map_or_else(|| format!("pair {i}"), |r| r.pair_label(i));
            format!("repeller {name}")
        }
    }

    /// # Panics
    /// When `mu` or `sigma` does not have `n_dofs` values (a programming error).
    fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
        let nd = self.chain.n_dofs();
        assert!(
            mu.len() == nd && sigma.len() == nd,
            "StepConstraints::evaluate: μ and σ need {nd} values"
        );
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut sc) => self.evaluate_with(mu, sigma, with_gradient, out, &mut sc),
            // Re-entered from inside a clearance model: use fresh buffers.
            Err(_) => self.evaluate_with(mu, sigma, with_gradient, out, &mut Scratch::default()),
        });
    }
}

#[cfg(test)]
mod tests;
