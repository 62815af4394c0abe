//! The four chance constraints (paper §2.2.2, method.md §5) and their probabilities.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_min, q_max | [`JointRange`] | bounds of one joint (rad) |
//! | X̄, d | [`Waypoint`] | target point (m) and distance threshold (m, 1 mm) |
//! | n, b | [`VirtualWall`] | allowed side n·x ≤ offset (offset = nᵀb) |
//! | margin | [`Repellers::margin`] | required clearance (m), default 0 |
//! | E, V | `e`, `v` | moment-matched mean and variance of c |
//!
//! Every probability comes with ∂F/∂E and ∂F/∂V (or ∂F/∂μ, ∂F/∂log σ for the joint range), so
//! the set can apply the chain rule through the moment matching. Degenerate variance
//! (V ≤ [`DEGENERATE_VARIANCE`]) gives probability 1 or 0 by the sign and zero partials.

use super::cdf::{
    gamma_cdf_with_derivatives, log_normal_cdf, log_regularized_lower_gamma, normal_cdf, normal_pdf,
};
use crate::geometry::distance::{
    AxisXy, CylinderSide, cylinder_beyond_side, distance_capsule_obstacle_below,
};
use crate::geometry::robot_geometry::MAX_CAPSULES_PER_LINK;
use crate::geometry::{
    ArmClearance, Capsule, CapsuleDistance, ClearanceModel, Obstacle, Wall,
    distance_capsule_obstacle,
};
use crate::robot::Kinematics;
use nalgebra::Vector3;
use std::sync::Arc;

/// Default waypoint distance threshold d (m): the paper's 1 mm.
pub const DEFAULT_WAYPOINT_TOLERANCE_M: f64 = 0.001;

/// Default confidence α of every constraint.
pub const DEFAULT_ALPHA: f64 = 0.95;

/// A variance at or below this (in the constraint's squared unit) is treated as zero: all
/// points agree to ~1e-150, far below any physical resolution, and 1/√V would overflow.
pub const DEGENERATE_VARIANCE: f64 = 1e-300;

/// Above this Gamma shape k = E²/V the waypoint uses the Normal limit N(E, V) of the Gamma
/// (relative error O(k^(−1/2)) ≤ 3e-5 in the CDF): the series and continued fraction need
/// O(√k) terms and would exceed their iteration cap.
pub const WAYPOINT_NORMAL_LIMIT_SHAPE: f64 = 1e9;

/// P(q_min < q_k < q_max) of one joint, from μ_k and σ_k directly (no moment matching).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointRange {
    /// The joint (dof index).
    pub dof: usize,
    /// q_min (rad); −∞ allowed.
    pub lower: f64,
    /// q_max (rad); +∞ allowed.
    pub upper: f64,
}

/// P(|FK(q) − X̄|² ≤ d²) with c = |FK(q) − X̄|² ~ Gamma(E²/V, E/V) by moment matching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// The frame whose origin must reach the target (the tool frame by default).
    pub frame: usize,
    /// X̄ in the world frame (m).
    pub target: Vector3<f64>,
    /// d (m).
    pub tolerance_m: f64,
}

/// P(n·FK(q) ≤ offset) with c = n·FK(q) − offset ~ N(E, V) by moment matching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualWall {
    /// The frame whose origin must stay on the allowed side (the tool frame by default).
    pub frame: usize,
    /// The wall (unit normal into the forbidden side, offset).
    pub wall: Wall,
}

/// Where the clearance of one pair is attained: a point fixed on a robot frame, and the unit
/// direction in which moving that point increases the clearance, so ∂c/∂q = nᵀ J(point).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Witness {
    /// The frame the point moves with.
    pub frame: usize,
    /// The witness point (world, m).
    pub point: Vector3<f64>,
    /// Unit direction that increases the clearance.
    pub normal: Vector3<f64>,
}

impl Default for Witness {
    fn default() -> Self {
        Witness {
            frame: 0,
            point: Vector3::zeros(),
            normal: Vector3::zeros(),
        }
    }
}

/// A [`ClearanceModel`] that also reports each pair's [`Witness`]. The repeller gradients then
/// reuse the value pass (∂c/∂q = nᵀ J at the stored witness) instead of computing every distance
/// a second time, and only for the pairs whose gradient is not exactly zero.
pub trait WitnessClearance: ClearanceModel {
    /// Writes `values[i]` (as [`ClearanceModel::clearances`]) and `witnesses[i]` for every pair.
    fn clearances_with_witnesses(
        &self,
        kin: &Kinematics,
        values: &mut [f64],
        witnesses: &mut [Witness],
    );

    /// The frame whose pose alone determines pair `i`'s value and witness, when there is one
    /// (`None`, the default, makes no such promise). Lets the constraint evaluation reuse a
    /// pair's result at every moment-matching point where that frame's pose is bit-identical.
    fn pair_frame(&self, _i: usize) -> Option<usize> {
        None
    }

    /// [`WitnessClearance::clearances_with_witnesses`] for the pairs with `needed[i]`; the other
    /// entries may be left as they are (the default writes them all).
    fn clearances_with_witnesses_of(
        &self,
        kin: &Kinematics,
        needed: &[bool],
        values: &mut [f64],
        witnesses: &mut [Witness],
    ) {
        let _ = needed;
        self.clearances_with_witnesses(kin, values, witnesses);
    }
}

/// One capsule's candidate for a link's distance to a cylinder in the witness pass: its exact
/// side probe (index; the normal is built only for the winner) or the full case analysis.
enum CylinderCandidate {
    Side(usize),
    Full(CapsuleDistance),
}

/// Margin (m) by which a capsule's lower bound must exceed the running minimum before
/// [`ArmClearance`]'s witness pass skips that capsule. The bound is exact in real arithmetic
/// (see `distance_capsule_obstacle_below`); the margin absorbs its rounding and the ≤ 1e-12 m by
/// which a near-vertical or near-horizontal segment's sampled ρ or h may exceed its minimum,
/// so a skipped capsule provably could not have become the minimum.
const CAPSULE_SKIP_MARGIN_M: f64 = 1e-9;

impl WitnessClearance for ArmClearance {
    /// The same distances as [`ArmClearance::clearances`] (each link's capsules are moved into
    /// the world once and the minimum over them is taken for every obstacle), with witnesses.
    /// A link's later capsules are skipped where a lower bound proves they cannot undercut the
    /// running minimum (by `CAPSULE_SKIP_MARGIN_M`), so every value and witness is exactly the
    /// one of the full minimum (`clearances_with_witnesses_reference` in the tests).
    fn clearances_with_witnesses(
        &self,
        kin: &Kinematics,
        values: &mut [f64],
        witnesses: &mut [Witness],
    ) {
        self.witness_pass(kin, None, values, witnesses);
    }

    /// Link `l`'s pairs depend on the pose of the link's frame only.
    fn pair_frame(&self, i: usize) -> Option<usize> {
        let (l, _) = self.pair(i);
        Some(self.geometry().links[l].frame)
    }

    /// Computes every link that has a needed pair (all of its pairs).
    fn clearances_with_witnesses_of(
        &self,
        kin: &Kinematics,
        needed: &[bool],
        values: &mut [f64],
        witnesses: &mut [Witness],
    ) {
        self.witness_pass(kin, Some(needed), values, witnesses);
    }
}

impl ArmClearance {
    /// The witness pass over every link, or only over links with a needed pair.
    fn witness_pass(
        &self,
        kin: &Kinematics,
        needed: Option<&[bool]>,
        values: &mut [f64],
        witnesses: &mut [Witness],
    ) {
        let n_obs = self.obstacles().len();
        let placeholder = Capsule {
            a: Vector3::zeros(),
            b: Vector3::zeros(),
            radius: 0.0,
        };
        let mut world = [placeholder; MAX_CAPSULES_PER_LINK];
        for (slot, &l) in self.links().iter().enumerate() {
            if needed.is_some_and(|n| !n[slot * n_obs..(slot + 1) * n_obs].contains(&true)) {
                continue;
            }
            let link = &self.geometry().links[l];
            let pose = &kin.frames[link.frame];
            for (w, c) in world.iter_mut().zip(&link.capsules) {
                *w = c.transformed(pose);
            }
            let n_caps = link.capsules.len().min(MAX_CAPSULES_PER_LINK);
            let world = &world[..n_caps];
            let mut axes = [AxisXy::default(); MAX_CAPSULES_PER_LINK];
            for (axis, cap) in axes.iter_mut().zip(world) {
                *axis = AxisXy::new(cap);
            }
            for (m, obstacle) in self.obstacles().iter().enumerate() {
                let i = slot * n_obs + m;
                let best = if n_caps == 0 {
                    self.closest(kin, slot, m)
                } else if let Obstacle::Cylinder(cyl) = obstacle {
                    // Every capsule's side probe first (independent arithmetic the processor
                    // overlaps), the values compared, and only the winner's normal built; the
                    // full case analysis only where a probe is not exact. The same candidates
                    // in the same order as the plain minimum, so the same winner.
                    let mut sides = [CylinderSide::default(); MAX_CAPSULES_PER_LINK];
                    for (side, axis) in sides.iter_mut().zip(&axes[..n_caps]) {
                        *side = CylinderSide::probe(axis, cyl);
                    }
                    let mut best_value = f64::INFINITY;
                    let mut best = None;
                    for (c, (cap, side)) in world.iter().zip(&sides).enumerate() {
                        let (value, candidate) = if side.is_exact_for(cyl) {
                            (side.value(cap.radius, cyl), CylinderCandidate::Side(c))
                        } else {
                            // A NaN minimum gives a NaN bound: nothing is skipped.
                            let bound = if c == 0 {
                                f64::INFINITY
                            } else {
                                best_value + CAPSULE_SKIP_MARGIN_M
                            };
                            match cylinder_beyond_side(cap, cyl, side, bound) {
                                Some(r) => (r.distance, CylinderCandidate::Full(r)),
                                None => continue,
                            }
                        };
                        // The first capsule always; a later one only when strictly nearer (a
                        // NaN never replaces).
                        if c == 0 || value < best_value {
                            best_value = value;
                            best = Some(candidate);
                        }
                    }
                    match best.expect("the first capsule is always a candidate") {
                        CylinderCandidate::Side(c) => sides[c].distance(&world[c], cyl),
                        CylinderCandidate::Full(r) => r,
                    }
                } else {
                    let mut best = distance_capsule_obstacle(&world[0], obstacle);
                    for cap in &world[1..] {
                        // A NaN minimum gives a NaN bound: nothing is skipped, nothing replaces it.
                        let bound = best.distance + CAPSULE_SKIP_MARGIN_M;
                        if let Some(r) = distance_capsule_obstacle_below(cap, obstacle, bound) {
                            if r.distance < best.distance {
                                best = r;
                            }
                        }
                    }
                    best
                };
                values[i] = best.distance;
                witnesses[i] = Witness {
                    frame: link.frame,
                    point: best.point,
                    normal: best.normal,
                };
            }
        }
    }
}

#[derive(Clone)]
enum RepellerModel {
    Plain(Arc<dyn ClearanceModel + Send + Sync>),
    Witness(Arc<dyn WitnessClearance + Send + Sync>),
}

/// P(clearance_i(q) ≥ margin) for every pair i of a [`ClearanceModel`], with the unclipped
/// signed clearance ~ N(E, V) by moment matching.
#[derive(Clone)]
pub struct Repellers {
    model: RepellerModel,
    /// Required clearance (m); 0 = no overlap.
    pub margin: f64,
}

impl Repellers {
    /// Repellers on every pair of any clearance model (gradients from its own gradient output).
    pub fn new(model: Arc<dyn ClearanceModel + Send + Sync>, margin: f64) -> Self {
        Repellers {
            model: RepellerModel::Plain(model),
            margin,
        }
    }

    /// Repellers on a model that reports witnesses (faster gradients; same values).
    pub fn with_witnesses(model: Arc<dyn WitnessClearance + Send + Sync>, margin: f64) -> Self {
        Repellers {
            model: RepellerModel::Witness(model),
            margin,
        }
    }

    /// Number of pairs.
    pub fn n_pairs(&self) -> usize {
        match &self.model {
            RepellerModel::Plain(m) => m.n_pairs(),
            RepellerModel::Witness(m) => m.n_pairs(),
        }
    }

    /// Label of pair `i`.
    pub fn pair_label(&self, i: usize) -> String {
        match &self.model {
            RepellerModel::Plain(m) => m.pair_label(i),
            RepellerModel::Witness(m) => m.pair_label(i),
        }
    }

    /// Clearances (and their joint gradients when `grads` is given) of every pair.
    pub fn clearances(&self, kin: &Kinematics, values: &mut [f64], grads: Option<&mut [f64]>) {
        match &self.model {
            RepellerModel::Plain(m) => m.clearances(kin, values, grads),
            RepellerModel::Witness(m) => m.clearances(kin, values, grads),
        }
    }

    /// The witness-reporting model, when there is one.
    pub fn witness_model(&self) -> Option<&(dyn WitnessClearance + Send + Sync)> {
        match &self.model {
            RepellerModel::Plain(_) => None,
            RepellerModel::Witness(m) => Some(m.as_ref()),
        }
    }
}

impl std::fmt::Debug for Repellers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Repellers")
            .field("n_pairs", &self.n_pairs())
            .field("witnesses", &self.witness_model().is_some())
            .field("margin", &self.margin)
            .finish()
    }
}

/// Below this F a constraint's gradient is assembled from its log form (∂ln F/∂E, ∂ln F/∂V,
/// finite where F and its partials underflow) and ∂F = F·∂ln F; above it from ∂F/∂E, ∂F/∂V
/// directly and ∂ln F = ∂F/F. Algorithm 1's Lagrangian switches to its log-form term at the
/// same F₀ (`optimize::step::LOG_FORM_BELOW`).
pub const LOG_FORM_BELOW: f64 = 0.01;

/// A probability and its partial derivatives with respect to the moments E and V of c, in
/// direct and in log form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MomentProbability {
    /// F.
    pub value: f64,
    /// ∂F/∂E.
    pub d_mean: f64,
    /// ∂F/∂V.
    pub d_var: f64,
    /// ln F, finite where F underflows (−∞ only for a certain violation).
    pub log_value: f64,
    /// ∂ln F/∂E.
    pub log_d_mean: f64,
    /// ∂ln F/∂V.
    pub log_d_var: f64,
}

impl MomentProbability {
    fn certain(holds: bool) -> Self {
        MomentProbability {
            value: if holds { 1.0 } else { 0.0 },
            d_mean: 0.0,
            d_var: 0.0,
            log_value: if holds { 0.0 } else { f64::NEG_INFINITY },
            log_d_mean: 0.0,
            log_d_var: 0.0,
        }
    }

    /// Whether the gradient is assembled from the log form ([`LOG_FORM_BELOW`]).
    pub fn uses_log_form(&self) -> bool {
        self.value < LOG_FORM_BELOW && self.log_value.is_finite()
    }

    /// The partials the gradient is assembled from: (∂ln F/∂E, ∂ln F/∂V) in the log form,
    /// else (∂F/∂E, ∂F/∂V).
    pub fn gradient_partials(&self) -> (f64, f64) {
        if self.uses_log_form() {
            (self.log_d_mean, self.log_d_var)
        } else {
            (self.d_mean, self.d_var)
        }
    }
}

/// P(c ≥ threshold) for c ~ N(e, v): F = Φ((e − threshold)/√v), ln F = ln Φ by
/// [`log_normal_cdf`].
pub fn normal_at_least(e: f64, v: f64, threshold: f64) -> MomentProbability {
    if v.is_nan() || e.is_nan() {
        return MomentProbability::certain(false);
    }
    if v <= DEGENERATE_VARIANCE {
        return MomentProbability::certain(e >= threshold);
    }
    let s = v.sqrt();
    let z = (e - threshold) / s;
    let pdf = normal_pdf(z);
    let value = normal_cdf(z);
    // The log form only where it is used (its continued fraction costs more than Φ).
    let (log_value, m) = if value < LOG_FORM_BELOW {
        log_normal_cdf(z)
    } else {
        (value.ln(), pdf / value)
    };
    MomentProbability {
        value,
        d_mean: pdf / s,
        d_var: -pdf * z / (2.0 * v),
        log_value,
        log_d_mean: m / s,
        log_d_var: -m * z / (2.0 * v),
    }
}

/// P(c ≤ threshold) for c ~ N(e, v): F = Φ((threshold − e)/√v).
pub fn normal_at_most(e: f64, v: f64, threshold: f64) -> MomentProbability {
    // P(c ≤ t) = P(−c ≥ −t); ∂/∂e flips sign, ∂/∂v does not.
    let p = normal_at_least(-e, v, -threshold);
    MomentProbability {
        d_mean: -p.d_mean,
        log_d_mean: -p.log_d_mean,
        ..p
    }
}

/// P(c ≤ d²) for c ≥ 0 moment-matched to Gamma(shape E²/V, rate E/V) (the waypoint); ln F by
/// [`log_regularized_lower_gamma`] where F < [`LOG_FORM_BELOW`].
pub fn gamma_at_most(e: f64, v: f64, d_squared: f64) -> MomentProbability {
    if v.is_nan() || e.is_nan() {
        return MomentProbability::certain(false);
    }
    if v <= DEGENERATE_VARIANCE || e <= 0.0 {
        return MomentProbability::certain(e <= d_squared);
    }
    let shape = e * e / v;
    let rate = e / v;
    if shape <= 0.0 || rate <= 0.0 {
        // E² underflowed against V: the Gamma's mass is all at c = 0 in the limit k → 0.
        return MomentProbability::certain(true);
    }
    if shape > WAYPOINT_NORMAL_LIMIT_SHAPE || !rate.is_finite() {
        return normal_at_most(e, v, d_squared);
    }
    let g = gamma_cdf_with_derivatives(d_squared, shape, rate);
    // k = E²/V, β = E/V: ∂k/∂E = 2E/V, ∂k/∂V = −E²/V², ∂β/∂E = 1/V, ∂β/∂V = −E/V².
    let d_mean = g.d_shape * 2.0 * e / v + g.d_rate / v;
    let d_var = -(g.d_shape * shape + g.d_rate * rate) / v;
    let (log_value, log_d_mean, log_d_var) = if g.value < LOG_FORM_BELOW {
        // ln P(k, y) with y = β d² = E d²/V: ∂y/∂E = d²/V, ∂y/∂V = −E d²/V².
        let y = rate * d_squared;
        let (lp, dk, dy) = log_regularized_lower_gamma(shape, y);
        (
            lp,
            dk * 2.0 * e / v + dy * d_squared / v,
            -(dk * shape + dy * y) / v,
        )
    } else {
        (g.value.ln(), d_mean / g.value, d_var / g.value)
    };
    MomentProbability {
        value: g.value,
        d_mean,
        d_var,
        log_value,
        log_d_mean,
        log_d_var,
    }
}

/// ln P(lower < q < upper) for q ~ N(mu, sigma²), with ∂ln F/∂μ and ∂ln F/∂log σ, finite
/// where F underflows (a mean far outside the range): there F = Φ(a)(1 − r) with a the nearer
/// bound's z on the mean's side, r = Φ(b)/Φ(a) the farther one's share, both from
/// [`log_normal_cdf`]. Inside the range (F cannot underflow there) ln of
/// [`joint_range_probability`]. (−∞, 0, 0) for a certain violation.
pub fn joint_range_log_probability(mu: f64, sigma: f64, lower: f64, upper: f64) -> (f64, f64, f64) {
    let (f, d_mu, d_ls) = joint_range_probability(mu, sigma, lower, upper);
    if !(mu.is_finite() && sigma.is_finite()) || sigma <= 0.0 || (lower < mu && mu < upper) {
        return if f > 0.0 {
            (f.ln(), d_mu / f, d_ls / f)
        } else {
            (f64::NEG_INFINITY, 0.0, 0.0)
        };
    }
    // Mirror a mean below the range onto one above it: with a = (near − μ)/σ ≤ 0 toward the
    // mean and b = (far − μ)/σ < a, F = Φ(a) − Φ(b) in both cases (for μ < lower, a = (μ −
    // lower)/σ, b = (μ − upper)/σ), and ∂a/∂μ = −s/σ, ∂b/∂μ = −s/σ with s = +1 above, −1 below.
    let (near, far, s) = if mu >= upper {
        (upper, lower, 1.0)
    } else {
        (lower, upper, -1.0)
    };
    let a = s * (near - mu) / sigma;
    let (la, ma) = log_normal_cdf(a);
    let (lb, mb, b) = if far.is_finite() {
        let b = s * (far - mu) / sigma;
        let (lb, mb) = log_normal_cdf(b);
        (lb, mb, b)
    } else {
        (f64::NEG_INFINITY, 0.0, 0.0)
    };
    // r = Φ(b)/Φ(a) < 1; 1 − r = −expm1(ln r) keeps its digits when r is near 1.
    let ln_r = lb - la;
    let r = ln_r.exp();
    let one_minus_r = -ln_r.exp_m1();
    if one_minus_r.is_nan() || one_minus_r <= 0.0 {
        return (f64::NEG_INFINITY, 0.0, 0.0);
    }
    // dF/dμ = (−s/σ)(φ(a) − φ(b)), dF/dlog σ = −(a φ(a) − b φ(b)); φ(a)/F = m_a/(1 − r),
    // φ(b)/F = m_b r/(1 − r).
    let d_log_mu = -s * (ma - mb * r) / (sigma * one_minus_r);
    let d_log_ls = -(a * ma - b * mb * r) / one_minus_r;
    (la + one_minus_r.ln(), d_log_mu, d_log_ls)
}

/// P(lower < q < upper) for q ~ N(mu, sigma²), with ∂F/∂μ and ∂F/∂log σ.
pub fn joint_range_probability(mu: f64, sigma: f64, lower: f64, upper: f64) -> (f64, f64, f64) {
    if !(mu.is_finite() && sigma.is_finite()) {
        return (0.0, 0.0, 0.0);
    }
    if sigma <= 0.0 {
        let inside = lower < mu && mu < upper;
        return (if inside { 1.0 } else { 0.0 }, 0.0, 0.0);
    }
    // Each bound contributes (Φ(z), φ(z), z φ(z)); an infinite bound contributes (1 or 0, 0, 0).
    let term = |bound: f64| -> (f64, f64, f64) {
        if bound == f64::INFINITY {
            (1.0, 0.0, 0.0)
        } else if bound == f64::NEG_INFINITY {
            (0.0, 0.0, 0.0)
        } else {
            let z = (bound - mu) / sigma;
            let p = normal_pdf(z);
            (normal_cdf(z), p, z * p)
        }
    };
    let (cu, pu, zpu) = term(upper);
    let (cl, pl, zpl) = term(lower);
    // F = Φ(b) − Φ(a); ∂z/∂μ = −1/σ, ∂z/∂log σ = −z. Below the range both Φ are near 1 and
    // their difference cancels: there F = Φ(−a) − Φ(−b), exact down to underflow.
    let value = if mu <= lower && lower.is_finite() {
        let far = if upper.is_finite() {
            normal_cdf((mu - upper) / sigma)
        } else {
            0.0
        };
        (normal_cdf((mu - lower) / sigma) - far).max(0.0)
    } else {
        (cu - cl).max(0.0)
    };
    let d_mu = (pl - pu) / sigma;
    let d_log_sigma = zpl - zpu;
    (value, d_mu, d_log_sigma)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    // Certainty is exactly 0.0 or 1.0 by contract, so these comparisons are exact on purpose.
    #[allow(clippy::float_cmp)]
    fn degenerate_variance_gives_certainty_and_no_nan() {
        assert_eq!(normal_at_least(0.1, 0.0, 0.0).value, 1.0);
        assert_eq!(normal_at_least(-0.1, 0.0, 0.0).value, 0.0);
        assert_eq!(normal_at_most(-0.1, 0.0, 0.0).value, 1.0);
        assert_eq!(gamma_at_most(0.0, 0.0, 1e-6).value, 1.0);
        assert_eq!(gamma_at_most(1e-4, 0.0, 1e-6).value, 0.0);
        let (f, a, b) = joint_range_probability(0.5, 0.0, 0.0, 1.0);
        assert_eq!((f, a, b), (1.0, 0.0, 0.0));
        let (f, a, b) = joint_range_probability(0.5, 0.1, f64::NEG_INFINITY, f64::INFINITY);
        assert_eq!((f, a, b), (1.0, 0.0, 0.0));
        for p in [
            normal_at_least(f64::NAN, 1.0, 0.0),
            gamma_at_most(1e-6, 1e-40, 1e-6),
            gamma_at_most(1e-300, 1e-290, 1e-6),
        ] {
            assert!(
                p.value.is_finite() && p.d_mean.is_finite() && p.d_var.is_finite(),
                "{p:?}"
            );
        }
    }

    /// The witness pass as first written (every capsule's full distance, the first strict
    /// minimum kept): the oracle of the fast pass.
    pub(crate) fn clearances_with_witnesses_reference(
        model: &ArmClearance,
        kin: &Kinematics,
        values: &mut [f64],
        witnesses: &mut [Witness],
    ) {
        let n_obs = model.obstacles().len();
        let mut world: [Option<Capsule>; MAX_CAPSULES_PER_LINK] = [None; MAX_CAPSULES_PER_LINK];
        for (slot, &l) in model.links().iter().enumerate() {
            let link = &model.geometry().links[l];
            let pose = &kin.frames[link.frame];
            for (w, c) in world.iter_mut().zip(&link.capsules) {
                *w = Some(c.transformed(pose));
            }
            let n_caps = link.capsules.len().min(MAX_CAPSULES_PER_LINK);
            for (m, obstacle) in model.obstacles().iter().enumerate() {
                let i = slot * n_obs + m;
                let mut best: Option<crate::geometry::CapsuleDistance> = None;
                for cap in world[..n_caps].iter().flatten() {
                    let r = distance_capsule_obstacle(cap, obstacle);
                    if best.is_none_or(|b| r.distance < b.distance) {
                        best = Some(r);
                    }
                }
                let best = best.unwrap_or_else(|| model.closest(kin, slot, m));
                values[i] = best.distance;
                witnesses[i] = Witness {
                    frame: link.frame,
                    point: best.point,
                    normal: best.normal,
                };
            }
        }
    }

    #[test]
    fn witness_pass_is_bit_identical_to_the_full_minimum() {
        use crate::geometry::{Cuboid, Cylinder, Obstacle, RobotGeometry, Sphere};
        use crate::robot::xarm7_gripper;
        use nalgebra::UnitQuaternion;
        use rand::{Rng, SeedableRng};
        let chain = xarm7_gripper();
        let geometry = RobotGeometry::xarm7(&chain).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut n_compared = 0;
        for scene in 0..40 {
            // Obstacles scattered around the arm's workspace, some touching or inside it.
            let mut obstacles = Vec::new();
            for _ in 0..4 {
                let (x, y) = (rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6));
                let z0 = rng.random_range(-0.2..0.5);
                obstacles.push(Obstacle::Cylinder(
                    Cylinder::new(x, y, z0, z0 + rng.random_range(0.05..0.6), 0.036).unwrap(),
                ));
            }
            obstacles.push(Obstacle::Cylinder(
                Cylinder::unbounded(0.3, -0.2, 0.05).unwrap(),
            ));
            if scene % 2 == 0 {
                obstacles.push(Obstacle::Sphere(Sphere {
                    center: Vector3::new(0.3, 0.1, 0.3),
                    radius: 0.08,
                }));
                obstacles.push(Obstacle::Box(Cuboid {
                    center: Vector3::new(0.25, -0.1, 0.2),
                    half_extents: Vector3::new(0.05, 0.1, 0.04),
                    rotation: UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
                }));
            }
            let model = ArmClearance::new(geometry.clone(), obstacles).unwrap();
            let n = model.n_pairs();
            for _ in 0..25 {
                let q: Vec<f64> = chain
                    .limits()
                    .iter()
                    .map(|&(lo, hi)| rng.random_range(lo.max(-3.0)..hi.min(3.0)))
                    .collect();
                let kin = chain.fk(&q).unwrap();
                let (mut v1, mut v2) = (vec![0.0; n], vec![0.0; n]);
                let (mut w1, mut w2) = (vec![Witness::default(); n], vec![Witness::default(); n]);
                model.clearances_with_witnesses(&kin, &mut v1, &mut w1);
                clearances_with_witnesses_reference(&model, &kin, &mut v2, &mut w2);
                for i in 0..n {
                    assert_eq!(v1[i].to_bits(), v2[i].to_bits(), "pair {i} at {q:?}");
                    assert_eq!(w1[i], w2[i], "pair {i} at {q:?}");
                }
                n_compared += n;
            }
        }
        assert!(n_compared > 10_000);
    }
}
