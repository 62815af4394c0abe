//! All constraints of one step, evaluated together: the [`ConstraintSet`] Algorithm 1 optimises.
//!
//! One evaluation (method.md §5):
//! 1. joint ranges directly from (μ, σ);
//! 2. forward kinematics once at every moment-matching point, shared by every Cartesian
//!    constraint (waypoints, walls) and the clearance model (repellers);
//! 3. E and V of every constraint's c over the points, then F and ∂F/∂E, ∂F/∂V;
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

use super::kinds::{
    JointRange, LOG_FORM_BELOW, MomentProbability, Repellers, VirtualWall, Waypoint, Witness,
    WitnessClearance, gamma_at_most, joint_range_log_probability, joint_range_probability,
    normal_at_least, normal_at_most,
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

mod lanes;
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
        Ok(StepConstraints {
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

    fn evaluate_with(
        &self,
        mu: &[f64],
        sigma: &[f64],
        with_gradient: bool,
        out: &mut Evaluation,
        sc: &mut Scratch,
    ) {
        let nd = self.chain.n_dofs();
        if !self.reset_and_joint_ranges(mu, sigma, with_gradient, out) {
            return;
        }
        let nc = self.n_cartesian();
        if nc == 0 {
            return;
        }
        let np = self.points.n_points();
        let n_pairs = self.n_pairs();
        // Buffers: rebuild the FK buffers when they were made for another chain.
        let stale = sc.kins.len() < np
            || sc.kins.first().is_some_and(|k| {
                k.frames.len() != self.template.frames.len()
                    || k.dof_frames != self.template.dof_frames
                    || k.prismatic != self.template.prismatic
                    || k.tool_frame != self.template.tool_frame
            });
        if stale {
            sc.kins = vec![self.template.clone(); np];
        }
        sc.q.resize(nd, 0.0);
        sc.values.resize(nc * np, 0.0);
        sc.clearance.resize(n_pairs, 0.0);
        // The witness model also for values only: it reuses every pair's value across the points
        // where its frame's pose repeats (the witnesses are a by-product).
        let witness_model = self.repellers.as_ref().and_then(|r| r.witness_model());
        if witness_model.is_some() {
            sc.witnesses.resize(np * n_pairs, Witness::default());
        }
        // Pass 1: forward kinematics and values at every point.
        if self.corners {
            self.corner_fk(mu, sigma, sc);
        } else {
            for s in 0..np {
                self.points.point_into(s, mu, sigma, &mut sc.q);
                self.chain.fk_into(&sc.q, &mut sc.kins[s]);
            }
        }
        self.values_pass(witness_model, sc);
        self.probabilities_pass(out, sc);
        if !with_gradient {
            return;
        }
        self.gradient_passes(sigma, out, sc);
        finish_log_form(out, &sc.log_rows, self.joint_ranges.len(), nd);
    }

    /// Pass 2 of [`StepConstraints::evaluate_with`]: the gradients of the active Cartesian
    /// constraints (in log form where `sc.log_rows` says so; [`finish_log_form`] completes them).
    fn gradient_passes(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let nd = self.chain.n_dofs();
        let nc = self.n_cartesian();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        let witness_model = self.repellers.as_ref().and_then(|r| r.witness_model());
        let any_point_active = sc.partials[..nw + nwall].iter().any(active);
        let any_pair_active = sc.partials[nw + nwall..nc].iter().any(active);
        // Pass 2: gradients, one constraint at a time, its sums over the points in local
        // accumulators: the same point terms in point order starting from 0 as a point-by-point
        // assembly (`evaluate_reference` in the tests), except a periodic repeller's, summed
        // over its period and scaled.
        sc.acc.clear();
        sc.acc.resize(2 * nd, 0.0);
        if any_point_active {
            self.point_gradients(sigma, out, sc);
        }
        if any_pair_active {
            match witness_model {
                Some(_) => self.witness_pair_gradients(sigma, out, sc),
                None => self.plain_pair_gradients(sigma, out, sc),
            }
        }
    }

    /// Resizes `out` (with the log-form buffers) and writes the joint ranges, directly and in
    /// log form ([`joint_range_log_probability`]). Returns false when μ or σ is not finite (then
    /// every probability stays 0 with zero gradients: never NaN). Shared by the fast path and
    /// the reference.
    fn reset_and_joint_ranges(
        &self,
        mu: &[f64],
        sigma: &[f64],
        with_gradient: bool,
        out: &mut Evaluation,
    ) -> bool {
        let nd = self.chain.n_dofs();
        out.reset(self.n_constraints(), nd, with_gradient);
        out.enable_log_form();
        if mu.iter().chain(sigma).any(|v| !v.is_finite()) {
            out.log_probabilities.fill(f64::NEG_INFINITY);
            return false;
        }
        for (j, r) in self.joint_ranges.iter().enumerate() {
            let (m, s) = (mu[r.dof], sigma[r.dof]);
            let (f, d_mu, d_ls) = joint_range_probability(m, s, r.lower, r.upper);
            out.probabilities[j] = f;
            let (lf, dl_mu, dl_ls) = if f < LOG_FORM_BELOW {
                joint_range_log_probability(m, s, r.lower, r.upper)
            } else {
                (f.ln(), d_mu / f, d_ls / f)
            };
            out.log_probabilities[j] = lf;
            if with_gradient {
                out.grad_mu[j * nd + r.dof] = d_mu;
                out.grad_log_sigma[j * nd + r.dof] = d_ls;
                out.log_grad_mu[j * nd + r.dof] = dl_mu;
                out.log_grad_log_sigma[j * nd + r.dof] = dl_ls;
            }
        }
        true
    }

    /// c_j of every Cartesian constraint at every point (`sc.values`), with the repellers'
    /// witnesses when `witness_model` is given.
    #[inline(never)]
    fn values_pass(
        &self,
        witness_model: Option<&(dyn WitnessClearance + Send + Sync)>,
        sc: &mut Scratch,
    ) {
        let np = self.points.n_points();
        let n_pairs = self.n_pairs();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        for s in 0..np {
            let kin = &sc.kins[s];
            for (i, w) in self.waypoints.iter().enumerate() {
                let p = kin.frames[w.frame].translation.vector;
                sc.values[i * np + s] = (p - w.target).norm_squared();
            }
            for (i, w) in self.walls.iter().enumerate() {
                let p = kin.frames[w.frame].translation.vector;
                sc.values[(nw + i) * np + s] = w.wall.normal.dot(&p) - w.wall.offset;
            }
            if let Some(r) = &self.repellers {
                match witness_model {
                    Some(m) if !self.pair_reps.is_empty() => {
                        // Pairs whose frame has the pose of an earlier point's are copied from
                        // it; a periodic pair's values are copied after the loop, its witnesses
                        // are read at the first P points only.
                        let needed = &self.pair_needed[s * n_pairs..(s + 1) * n_pairs];
                        m.clearances_with_witnesses_of(
                            kin,
                            needed,
                            &mut sc.clearance,
                            &mut sc.witnesses[s * n_pairs..(s + 1) * n_pairs],
                        );
                        for (i, &computed) in needed.iter().enumerate() {
                            let row = (nw + nwall + i) * np;
                            if computed {
                                sc.values[row + s] = sc.clearance[i];
                            } else if self.pair_period[i] == 0 {
                                let rep = self.pair_reps[i * np + s];
                                sc.values[row + s] = sc.values[row + rep];
                                sc.witnesses[s * n_pairs + i] = sc.witnesses[rep * n_pairs + i];
                            }
                        }
                        continue;
                    }
                    Some(m) => m.clearances_with_witnesses(
                        kin,
                        &mut sc.clearance,
                        &mut sc.witnesses[s * n_pairs..(s + 1) * n_pairs],
                    ),
                    None => r.clearances(kin, &mut sc.clearance, None),
                }
                for (i, c) in sc.clearance.iter().enumerate() {
                    sc.values[(nw + nwall + i) * np + s] = *c;
                }
            }
        }
        if witness_model.is_some() && !self.pair_reps.is_empty() {
            for (i, &period) in self.pair_period.iter().enumerate() {
                let row = &mut sc.values[(nw + nwall + i) * np..(nw + nwall + i + 1) * np];
                if period > 0 {
                    for start in (period..np).step_by(period) {
                        let len = period.min(np - start);
                        row.copy_within(0..len, start);
                    }
                }
            }
        }
    }

    /// E, V, F and ∂F/∂E, ∂F/∂V of every Cartesian constraint (`sc.moments`, `sc.partials`).
    #[inline(never)]
    fn probabilities_pass(&self, out: &mut Evaluation, sc: &mut Scratch) {
        let np = self.points.n_points();
        let nr = self.joint_ranges.len();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        sc.partials.clear();
        sc.log_rows.clear();
        sc.moments.clear();
        for c in 0..self.n_cartesian() {
            let vals = &sc.values[c * np..(c + 1) * np];
            let (e, v) = super::moment::moments(vals, &self.points.weights);
            let p = if c < nw {
                let d = self.waypoints[c].tolerance_m;
                gamma_at_most(e, v, d * d)
            } else if c < nw + nwall {
                normal_at_most(e, v, 0.0)
            } else {
                normal_at_least(e, v, self.repellers.as_ref().map_or(0.0, |r| r.margin))
            };
            out.probabilities[nr + c] = p.value;
            out.log_probabilities[nr + c] = p.log_value;
            let (q, log) = with_gradient_partials(p);
            sc.partials.push(q);
            sc.log_rows.push(log);
            sc.moments.push((e, v));
        }
    }

    /// Gradients of the active waypoints and walls.
    #[inline(never)]
    fn point_gradients(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let nd = self.chain.n_dofs();
        let np = self.points.n_points();
        let nr = self.joint_ranges.len();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        let weights = &self.points.weights[..np];
        let sigma = &sigma[..nd];
        let mut jac_frame = usize::MAX;
        for c in 0..nw + nwall {
            let pr = sc.partials[c];
            if !active(&pr) {
                continue;
            }
            let frame = if c < nw {
                self.waypoints[c].frame
            } else {
                self.walls[c - nw].frame
            };
            if frame != jac_frame {
                // The frame origin's Jacobian columns at every point, shared by every
                // constraint on that frame.
                sc.point_jac.resize(np * nd, Vector3::zeros());
                for (kin, cols) in sc.kins[..np].iter().zip(sc.point_jac.chunks_exact_mut(nd)) {
                    let p = kin.frames[frame].translation.vector;
                    kin.point_jacobian_into(frame, &p, cols);
                }
                if nd <= LANES {
                    sc.jac_lanes.resize(np, JacobianLanes::default());
                    for (s, (l, cols)) in sc
                        .jac_lanes
                        .iter_mut()
                        .zip(sc.point_jac.chunks_exact(nd))
                        .enumerate()
                    {
                        *l = JacobianLanes::default();
                        for (k, col) in cols.iter().enumerate() {
                            for x in 0..3 {
                                l.col[x][k] = col[x];
                            }
                        }
                        l.u[..nd].copy_from_slice(self.points.offset(s));
                    }
                }
                jac_frame = frame;
            }
            let (e, _) = sc.moments[c];
            let vals = &sc.values[c * np..(c + 1) * np];
            let row = (nr + c) * nd;
            let dir_at = |s: usize| {
                if c < nw {
                    let w = &self.waypoints[c];
                    2.0 * (sc.kins[s].frames[w.frame].translation.vector - w.target)
                } else {
                    self.walls[c - nw].wall.normal
                }
            };
            if nd <= LANES {
                // Every dof at once: the same operations per dof, the same point order.
                let mut sigma_lanes = [0.0; LANES];
                sigma_lanes[..nd].copy_from_slice(sigma);
                let (mut gm, mut gl) = ([0.0; LANES], [0.0; LANES]);
                for (s, l) in sc.jac_lanes[..np].iter().enumerate() {
                    let dir = dir_at(s);
                    let a = weights[s] * (pr.d_mean + 2.0 * pr.d_var * (vals[s] - e));
                    let g = directional_lanes(l, &[dir.x, dir.y, dir.z], a);
                    for k in 0..LANES {
                        gm[k] += g[k];
                        gl[k] += g[k] * l.u[k] * sigma_lanes[k];
                    }
                }
                out.grad_mu[row..row + nd].copy_from_slice(&gm[..nd]);
                out.grad_log_sigma[row..row + nd].copy_from_slice(&gl[..nd]);
                continue;
            }
            let (gm, gl) = sc.acc.split_at_mut(nd);
            let gl = &mut gl[..nd];
            gm.fill(0.0);
            gl.fill(0.0);
            for s in 0..np {
                let dir = dir_at(s);
                let a = weights[s] * (pr.d_mean + 2.0 * pr.d_var * (vals[s] - e));
                let u = &self.points.offset(s)[..nd];
                let jac = &sc.point_jac[s * nd..(s + 1) * nd];
                for k in 0..nd {
                    let g = a * dir.dot(&jac[k]);
                    gm[k] += g;
                    gl[k] += g * u[k] * sigma[k];
                }
            }
            out.grad_mu[row..row + nd].copy_from_slice(gm);
            out.grad_log_sigma[row..row + nd].copy_from_slice(gl);
        }
    }

    /// Gradients of the active repellers from the stored witnesses.
    #[inline(never)]
    fn witness_pair_gradients(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let nd = self.chain.n_dofs();
        let np = self.points.n_points();
        let nr = self.joint_ranges.len();
        let n_pairs = self.n_pairs();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        let weights = &self.points.weights[..np];
        let sigma = &sigma[..nd];
        // ∂c/∂q_k = nᵀ (a_k × (p − o_k)) = a_k · (p × n) + (o_k × a_k) · n for a revolute
        // dof (a_k axis, o_k origin), nᵀ a_k for a prismatic one, 0 for dofs after the
        // witness's frame: one cross product per pair instead of one per dof.
        sc.origin_x_axis.resize(np * nd, Vector3::zeros());
        for (kin, oxa) in sc.kins[..np]
            .iter()
            .zip(sc.origin_x_axis.chunks_exact_mut(nd))
        {
            for ((x, o), a) in oxa.iter_mut().zip(&kin.origins).zip(&kin.axes) {
                *x = o.cross(a);
            }
        }
        // The same by lane, at the points a periodic pair reads.
        let max_period = self.pair_period.iter().copied().max().unwrap_or(0);
        sc.dof_lanes.resize(max_period, DofLanes::default());
        for (s, (d, oxa)) in sc
            .dof_lanes
            .iter_mut()
            .zip(sc.origin_x_axis.chunks_exact(nd))
            .enumerate()
        {
            let axes = &sc.kins[s].axes;
            let u = self.points.offset(s);
            for k in 0..nd {
                for c in 0..3 {
                    d.axis[c][k] = axes[k][c];
                    d.oxa[c][k] = oxa[k][c];
                }
                d.u[k] = u[k];
            }
        }
        let dof_frames = &self.template.dof_frames[..nd];
        let prismatic = &self.template.prismatic[..nd];
        let prefix_revolute =
            !prismatic.contains(&true) && dof_frames.windows(2).all(|f| f[0] <= f[1]);
        for i in 0..n_pairs {
            let c = nw + nwall + i;
            let pr = sc.partials[c];
            if !active(&pr) {
                continue;
            }
            let (e, _) = sc.moments[c];
            let period = self.pair_period.get(i).copied().unwrap_or(0);
            if period > 0 {
                let row = (nr + c) * nd;
                let (gm, gl) = periodic_pair_gradient(
                    PairTerms {
                        i,
                        c,
                        n_pairs,
                        period,
                        a_mean: pr.d_mean,
                        a_var: 2.0 * pr.d_var,
                        e,
                        dof_frames,
                        sigma,
                        points: &self.points,
                    },
                    weights,
                    sc,
                );
                out.grad_mu[row..row + nd].copy_from_slice(&gm[..nd]);
                out.grad_log_sigma[row..row + nd].copy_from_slice(&gl[..nd]);
                continue;
            }
            let (gm, gl) = sc.acc.split_at_mut(nd);
            let gl = &mut gl[..nd];
            gm.fill(0.0);
            gl.fill(0.0);
            let vals = &sc.values[c * np..(c + 1) * np];
            sc.terms.resize(np * nd, (0.0, 0.0));
            for s in 0..np {
                let w = sc.witnesses[s * n_pairs + i];
                if prefix_revolute {
                    // Sorted dof frames: the dofs moving the witness's frame are a prefix.
                    let nk = dof_frames.partition_point(|&f| f <= w.frame);
                    let rep = self.pair_reps.get(i * np + s).copied().unwrap_or(s);
                    if rep != s && weights[rep].to_bits() == weights[s].to_bits() {
                        // Same witness, value, weight, and (on these dofs) axes, origins and
                        // offsets as at `rep`: the same terms, added again in point order.
                        for k in 0..nk {
                            let (tm, tl) = sc.terms[rep * nd + k];
                            gm[k] += tm;
                            gl[k] += tl;
                        }
                        continue;
                    }
                    let pxn = w.point.cross(&w.normal);
                    let a = weights[s] * (pr.d_mean + 2.0 * pr.d_var * (vals[s] - e));
                    let u = &self.points.offset(s)[..nd];
                    let axes = &sc.kins[s].axes[..nd];
                    let oxa = &sc.origin_x_axis[s * nd..(s + 1) * nd];
                    let terms = &mut sc.terms[s * nd..(s + 1) * nd];
                    for k in 0..nk {
                        let g = a * (axes[k].dot(&pxn) + oxa[k].dot(&w.normal));
                        let l = g * u[k] * sigma[k];
                        terms[k] = (g, l);
                        gm[k] += g;
                        gl[k] += l;
                    }
                    continue;
                }
                let pxn = w.point.cross(&w.normal);
                let a = weights[s] * (pr.d_mean + 2.0 * pr.d_var * (vals[s] - e));
                let u = &self.points.offset(s)[..nd];
                let axes = &sc.kins[s].axes[..nd];
                let oxa = &sc.origin_x_axis[s * nd..(s + 1) * nd];
                for k in 0..nd {
                    if dof_frames[k] > w.frame {
                        continue;
                    }
                    let dc = if prismatic[k] {
                        w.normal.dot(&axes[k])
                    } else {
                        axes[k].dot(&pxn) + oxa[k].dot(&w.normal)
                    };
                    let g = a * dc;
                    gm[k] += g;
                    gl[k] += g * u[k] * sigma[k];
                }
            }
            let row = (nr + c) * nd;
            out.grad_mu[row..row + nd].copy_from_slice(gm);
            out.grad_log_sigma[row..row + nd].copy_from_slice(gl);
        }
    }

    /// Gradients of the active repellers from the clearance model's own gradients.
    #[inline(never)]
    fn plain_pair_gradients(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let nd = self.chain.n_dofs();
        let np = self.points.n_points();
        let nr = self.joint_ranges.len();
        let n_pairs = self.n_pairs();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        let weights = &self.points.weights[..np];
        let sigma = &sigma[..nd];
        let r = self
            .repellers
            .as_ref()
            .expect("pairs exist only with repellers");
        sc.clearance_grad.resize(n_pairs * nd, 0.0);
        for (s, (kin, w_s)) in sc.kins[..np].iter().zip(weights).enumerate() {
            let u = self.points.offset(s);
            r.clearances(kin, &mut sc.clearance, Some(&mut sc.clearance_grad));
            for i in 0..n_pairs {
                let c = nw + nwall + i;
                let pr = sc.partials[c];
                if !active(&pr) {
                    continue;
                }
                let (e, _) = sc.moments[c];
                let a = w_s * (pr.d_mean + 2.0 * pr.d_var * (sc.values[c * np + s] - e));
                let row = (nr + c) * nd;
                for k in 0..nd {
                    let g = a * sc.clearance_grad[i * nd + k];
                    out.grad_mu[row + k] += g;
                    out.grad_log_sigma[row + k] += g * u[k] * sigma[k];
                }
            }
        }
    }

    /// Forward kinematics of all 2^D corners, sharing prefixes: corners are visited in the
    /// order of a depth-first walk over the dofs (dof 0 outermost), so consecutive corners share
    /// every joint before the first dof whose sign changes, and only the joints from there on are
    /// recomputed (254 instead of 896 revolute steps for D = 7). The two rotations per dof are
    /// computed once. Every frame gets exactly the floating-point operations of
    /// [`Chain::fk_into`] in the same order, so the results are identical to it.
    #[inline(never)]
    fn corner_fk(&self, mu: &[f64], sigma: &[f64], sc: &mut Scratch) {
        let joints = self.chain.joints();
        let nd = self.chain.n_dofs();
        sc.corner_rot.clear();
        sc.corner_shift.clear();
        for (d, &ji) in self.dof_joint.iter().enumerate() {
            let v = [mu[d] - 2.0 * sigma[d], mu[d] + 2.0 * sigma[d]];
            let axis = &joints[ji].axis;
            sc.corner_rot.push([
                UnitQuaternion::from_axis_angle(axis, v[0]),
                UnitQuaternion::from_axis_angle(axis, v[1]),
            ]);
            sc.corner_shift.push(v);
        }
        let np = 1usize << nd;
        let mut prev: Option<usize> = None;
        for r in 0..np {
            // Corner index s: bit d is the sign of dof d; in the walk, dof 0 is r's top bit.
            let s = r.reverse_bits() >> (usize::BITS as usize - nd);
            let k0 = if r == 0 {
                0
            } else {
                nd - 1 - r.trailing_zeros() as usize
            };
            let j0 = if k0 == 0 { 0 } else { self.dof_joint[k0] };
            if let Some(p) = prev {
                let (src, dst) = if p < s {
                    let (a, b) = sc.kins.split_at_mut(s);
                    (&a[p], &mut b[0])
                } else {
                    let (a, b) = sc.kins.split_at_mut(p);
                    (&b[0], &mut a[s])
                };
                dst.frames[..=j0].copy_from_slice(&src.frames[..=j0]);
                dst.origins[..k0].copy_from_slice(&src.origins[..k0]);
                dst.axes[..k0].copy_from_slice(&src.axes[..k0]);
            }
            let kin = &mut sc.kins[s];
            if r == 0 {
                kin.frames[0] = nalgebra::Isometry3::identity();
            }
            let mut pose = kin.frames[j0];
            let mut d = k0;
            for (i, joint) in joints.iter().enumerate().skip(j0) {
                pose *= joint.origin;
                match joint.kind {
                    JointKind::Fixed => {}
                    JointKind::Revolute => {
                        let bit = (s >> d) & 1;
                        kin.origins[d] = pose.translation.vector;
                        kin.axes[d] = pose.rotation * joint.axis.into_inner();
                        pose.rotation *= sc.corner_rot[d][bit];
                        d += 1;
                    }
                    JointKind::Prismatic => {
                        let bit = (s >> d) & 1;
                        kin.origins[d] = pose.translation.vector;
                        let axis_world = pose.rotation * joint.axis.into_inner();
                        kin.axes[d] = axis_world;
                        pose.translation = Translation3::from(
                            pose.translation.vector + axis_world * sc.corner_shift[d][bit],
                        );
                        d += 1;
                    }
                }
                kin.frames[i + 1] = pose;
            }
            prev = Some(s);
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
mod tests {
    use super::*;
    use crate::robot::xarm7_gripper;

    #[test]
    fn corner_fk_is_identical_to_fk_of_every_corner() {
        let chain = Arc::new(xarm7_gripper());
        let c = StepConstraints::new(
            chain.clone(),
            MomentSet::Corners,
            vec![],
            vec![],
            vec![],
            None,
        )
        .unwrap();
        let mu = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
        let sigma = [0.03, 0.04, 0.03, 0.05, 0.03, 0.04, 0.05];
        let mut sc = Scratch {
            kins: vec![Kinematics::new(&chain); 128],
            ..Scratch::default()
        };
        c.corner_fk(&mu, &sigma, &mut sc);
        let mut q = vec![0.0; 7];
        let mut reference = Kinematics::new(&chain);
        for s in 0..128 {
            c.points.point_into(s, &mu, &sigma, &mut q);
            chain.fk_into(&q, &mut reference);
            let k = &sc.kins[s];
            for (a, b) in k.frames.iter().zip(&reference.frames) {
                assert_eq!(a.translation.vector, b.translation.vector, "corner {s}");
                assert_eq!(a.rotation.coords, b.rotation.coords, "corner {s}");
            }
            assert_eq!(k.axes, reference.axes);
            assert_eq!(k.origins, reference.origins);
        }
    }

    /// The bench-like step: joint ranges, waypoints and walls (on the tool and on frame 6) near
    /// the current spread, and the xArm7's links against three cylinders `gap` m from the arm.
    fn arm_step(mu: &[f64], set: MomentSet, gap: f64, witness: bool) -> StepConstraints {
        use super::super::kinds::JointRange;
        use crate::geometry::{ArmClearance, Cylinder, Obstacle, RobotGeometry, Wall};
        let chain = Arc::new(xarm7_gripper());
        let kin = chain.fk(mu).unwrap();
        let tool = kin.tool().translation.vector;
        let elbow = kin.frames[4].translation.vector;
        let tf = chain.tool_frame();
        let ranges = (0..7)
            .map(|k| JointRange {
                dof: k,
                lower: mu[k] - 0.1,
                upper: mu[k] + 0.08,
            })
            .collect();
        let waypoints = vec![
            Waypoint {
                frame: tf,
                target: tool + Vector3::new(0.0005, 0.0, 0.0),
                tolerance_m: 0.001,
            },
            Waypoint {
                frame: 6,
                target: kin.frames[6].translation.vector + Vector3::new(0.0, 0.01, 0.0),
                tolerance_m: 0.02,
            },
        ];
        let walls = [
            (tf, Vector3::y(), tool.y + 0.05),
            (tf, -Vector3::z(), -(tool.z - 0.1)),
            (6, Vector3::x(), kin.frames[6].translation.vector.x + 0.03),
            // The mean tool point 3 cm on the wrong side: F far below the log form's F₀.
            (tf, -Vector3::y(), -(tool.y + 0.03)),
        ]
        .into_iter()
        .map(|(frame, normal, offset)| VirtualWall {
            frame,
            wall: Wall { normal, offset },
        })
        .collect();
        let cylinders = [
            (tool.x + 0.08 + gap, tool.y),
            (elbow.x, elbow.y + 0.12 + gap),
            (tool.x - 0.1 - gap, tool.y - 0.1 - gap),
        ]
        .map(|(x, y)| Obstacle::Cylinder(Cylinder::new(x, y, 0.0, 0.6, 0.036).unwrap()))
        .to_vec();
        let geometry = RobotGeometry::xarm7(&chain).unwrap();
        let model = Arc::new(ArmClearance::new(geometry, cylinders).unwrap());
        let repellers = if witness {
            Repellers::with_witnesses(model, 0.0)
        } else {
            Repellers::new(model, 0.0)
        };
        StepConstraints::new(chain, set, ranges, waypoints, walls, Some(repellers)).unwrap()
    }

    fn assert_bits_equal(label: &str, a: &[f64], b: &[f64]) {
        assert_eq!(a.len(), b.len(), "{label}");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert_eq!(x.to_bits(), y.to_bits(), "{label}[{i}]: {x:e} vs {y:e}");
        }
    }

    /// Each gradient row (one constraint's 7 entries) within `PERIODIC_SUM_ROUNDING` of its
    /// largest |entry|; returns how many entries were not bit-identical.
    fn assert_rows_close(label: &str, a: &[f64], b: &[f64], nd: usize) -> usize {
        assert_eq!(a.len(), b.len(), "{label}");
        let mut n_differ = 0;
        for (j, (ra, rb)) in a.chunks(nd).zip(b.chunks(nd)).enumerate() {
            let scale = rb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (k, (x, y)) in ra.iter().zip(rb).enumerate() {
                let tol = super::super::prec::PERIODIC_SUM_ROUNDING * scale;
                assert!(
                    (x - y).abs() <= tol,
                    "{label}: constraint {j} dof {k}: {x:e} vs {y:e} (tolerance {tol:e})"
                );
                n_differ += usize::from(x.to_bits() != y.to_bits());
            }
        }
        n_differ
    }

    #[test]
    fn fast_evaluation_matches_the_reference() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let base = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
        let mut n_nonzero = 0;
        let mut n_rounded = 0;
        let mut n_log_rows = 0;
        for case in 0..24 {
            let mu: Vec<f64> = base
                .iter()
                .map(|m| m + rng.random_range(-0.3..0.3))
                .collect();
            let sigma: Vec<f64> = (0..7).map(|_| rng.random_range(0.005..0.08)).collect();
            let set = if case % 3 == 2 {
                MomentSet::SigmaPoints { kappa: 1.0 }
            } else {
                MomentSet::Corners
            };
            let gap = [0.0, 0.02, 0.5][case % 3];
            let c = arm_step(&mu, set, gap, case % 4 != 3);
            let (mut fast, mut slow) = (Evaluation::default(), Evaluation::default());
            c.evaluate(&mu, &sigma, true, &mut fast);
            c.evaluate_reference(&mu, &sigma, true, &mut slow);
            let label = format!("case {case} with gradient");
            assert_bits_equal(&label, &fast.probabilities, &slow.probabilities);
            // Ranges, waypoints and walls (the rows before the repellers) bit for bit; the
            // repellers within the periodic sum's rounding.
            let n_pairs = c.repellers().map_or(0, |r| r.n_pairs());
            let point_rows = (c.n_constraints() - n_pairs) * 7;
            assert_bits_equal(
                &label,
                &fast.grad_mu[..point_rows],
                &slow.grad_mu[..point_rows],
            );
            assert_bits_equal(
                &label,
                &fast.grad_log_sigma[..point_rows],
                &slow.grad_log_sigma[..point_rows],
            );
            n_rounded += assert_rows_close(&label, &fast.grad_mu, &slow.grad_mu, 7);
            n_rounded += assert_rows_close(&label, &fast.grad_log_sigma, &slow.grad_log_sigma, 7);
            // The log form the same way: ln F bit for bit, its gradient rows as the direct ones.
            assert_bits_equal(&label, &fast.log_probabilities, &slow.log_probabilities);
            assert_bits_equal(
                &label,
                &fast.log_grad_mu[..point_rows],
                &slow.log_grad_mu[..point_rows],
            );
            assert_bits_equal(
                &label,
                &fast.log_grad_log_sigma[..point_rows],
                &slow.log_grad_log_sigma[..point_rows],
            );
            assert_rows_close(&label, &fast.log_grad_mu, &slow.log_grad_mu, 7);
            assert_rows_close(
                &label,
                &fast.log_grad_log_sigma,
                &slow.log_grad_log_sigma,
                7,
            );
            let nr = c.joint_ranges().len();
            n_log_rows += (nr..c.n_constraints())
                .filter(|&j| {
                    fast.probabilities[j] < LOG_FORM_BELOW
                        && fast.log_grad_mu[j * 7..(j + 1) * 7]
                            .iter()
                            .any(|g| *g != 0.0)
                })
                .count();
            n_nonzero += fast.grad_mu.iter().filter(|g| **g != 0.0).count();
            // Values only: the fast path computes the clearances as the gradient path does (the
            // witness model, every pair's value reused where its frame's pose repeats), so its
            // probabilities are bit for bit those of the reference with gradients. The
            // reference's values-only path uses the plain model, whose capsules are moved by a
            // rotation matrix instead of the quaternion: the same values up to rounding.
            let (mut values, mut plain) = (Evaluation::default(), Evaluation::default());
            c.evaluate(&mu, &sigma, false, &mut values);
            c.evaluate_reference(&mu, &sigma, false, &mut plain);
            let label = format!("case {case} values only");
            assert_bits_equal(&label, &values.probabilities, &slow.probabilities);
            assert!(values.grad_mu.is_empty() && values.grad_log_sigma.is_empty());
            for (j, (a, b)) in values
                .probabilities
                .iter()
                .zip(&plain.probabilities)
                .enumerate()
            {
                assert!(
                    (a - b).abs() <= super::super::prec::VALUES_ONLY_ROUNDING,
                    "{label}[{j}]: {a:e} vs the plain model's {b:e}"
                );
            }
        }
        // The comparison covers real gradients, not only skipped (zero) ones, and the periodic
        // sums really ran (their rounding differs from the reference's somewhere).
        assert!(n_nonzero > 1000, "{n_nonzero}");
        // Cartesian rows in log form were compared, not only direct ones.
        assert!(n_log_rows >= 24, "{n_log_rows}");
        assert!(
            n_rounded > 0,
            "no periodic repeller gradient differed from the reference"
        );
    }
}
