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
//!
//! The probability forms live in `kinds/probability.rs`, the repellers' witness pass in
//! `kinds/witness.rs`.

use super::cdf::{
    gamma_cdf_with_derivatives, log_normal_cdf, log_regularized_lower_gamma, normal_cdf, normal_pdf,
};
use crate::geometry::distance::{
    AxisXy, BeyondSide, CylinderSide, RimSearch, cylinder_beyond_side,
    distance_capsule_obstacle_below,
};
use crate::geometry::robot_geometry::MAX_CAPSULES_PER_LINK;
use crate::geometry::{
    ArmClearance, Capsule, CapsuleDistance, ClearanceModel, Cylinder, Obstacle, Wall,
    distance_capsule_obstacle,
};
use crate::robot::Kinematics;
use nalgebra::Vector3;
use std::sync::Arc;

mod probability;
mod witness;

pub use probability::{
    LOG_FORM_BELOW, MomentProbability, gamma_at_most, joint_range_log_probability,
    joint_range_probability, normal_at_least, normal_at_most,
};
pub use witness::{Witness, WitnessClearance, WitnessQuery};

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

#[derive(Clone)]
enum RepellerModel {
    Plain(Arc<dyn ClearanceModel + Send + Sync>),
    Witness(Arc<dyn WitnessClearance + Send + Sync>),
}

/// P(clearance_i(q) ≥ margin) for every pair i of a [`ClearanceModel`], with the unclipped
/// signed clearance ~ N(E, V) by moment matching; with [`Repellers::mean_guard`] (off by
/// default) the smaller of that estimate and the first-order one at the mean configuration.
#[derive(Clone)]
pub struct Repellers {
    model: RepellerModel,
    /// Required clearance (m); 0 = no overlap.
    pub margin: f64,
    /// The mean guard (off by default; on, a departure from the paper's corner-only estimate,
    /// method.md §5): each pair's F is min(F_S, F_μ), with F_S = Φ((E − margin)/√V)
    /// the moment-matched estimate of the point set S and F_μ = Φ((c(μ) − margin)/√(V/m₂)) the
    /// first-order (delta-method) estimate centred at the mean configuration, its variance the
    /// set's V scaled to the linear one (m₂ = Σ_s w_s u_s,k², 4 for the corners: exact for a
    /// linear c). The corners μ ± 2σ lie 2√D σ from μ (5.3σ for D = 7) and can all clear an
    /// obstacle that holds the mean configuration's link: F_S ≈ 1 there while the sampled
    /// share is 0.23–0.85 (Table 4 segment_1 c2, seed 11). F_μ < 0.5 whenever c(μ) < margin,
    /// so such a step is never accepted. For a linear c, F_μ ≥ F_S wherever F_S ≥ 0.5: the
    /// guard changes nothing there. It is a rule, not a bound: a distribution symmetric about
    /// μ can have F ≥ α with c(μ) < margin (an obstacle thin against the spread: c(q) = |q| − r
    /// in 1-D, q ~ N(0, σ²), has F = 2(1 − Φ(r/σ)) ≥ 0.95 for σ ≥ 16 r), which the guard
    /// rejects. Off: the paper's estimate F_S.
    ///
    /// Why off by default (Table 4, seed 11, 2026-12-17, BENCHMARKS.md Session 11 `t4c2`): on,
    /// segment_1 c2 verifies (1350 evaluations, 3 passes, range kept 0.777; off: 2031, 8,
    /// 0.738, not verified), but segment_1 c12 and segment_2 c21, verified off, end with their
    /// passes `Infeasible` on (5136 and 4826 evaluations), and the range kept falls by
    /// 0.006 on average: a new failure for each one mended, so the paper's estimate stays the
    /// default until the passes cope with the guard's stricter steps.
    pub mean_guard: bool,
}

impl Repellers {
    /// Repellers on every pair of any clearance model (gradients from its own gradient output),
    /// the mean guard off.
    pub fn new(model: Arc<dyn ClearanceModel + Send + Sync>, margin: f64) -> Self {
        Repellers {
            model: RepellerModel::Plain(model),
            margin,
            mean_guard: false,
        }
    }

    /// Repellers on a model that reports witnesses (faster gradients; same values), the mean
    /// guard off.
    pub fn with_witnesses(model: Arc<dyn WitnessClearance + Send + Sync>, margin: f64) -> Self {
        Repellers {
            model: RepellerModel::Witness(model),
            margin,
            mean_guard: false,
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
            .field("mean_guard", &self.mean_guard)
            .finish()
    }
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
        mut q: WitnessQuery<'_>,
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
                q.write(i, link.frame, &best);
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
                model.clearances_with_witnesses(&kin, WitnessQuery::all(&mut v1, &mut w1));
                clearances_with_witnesses_reference(
                    &model,
                    &kin,
                    WitnessQuery::all(&mut v2, &mut w2),
                );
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
