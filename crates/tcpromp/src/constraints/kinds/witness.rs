//! Repeller clearances with witnesses: where each pair's clearance is attained, so the
//! gradient pass needs no second distance query (∂c/∂q = nᵀ J(point)); the arm's pass.

use super::*;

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

/// What a [`WitnessClearance::clearances_with_witnesses`] computes and where it writes: every
/// pair, or with `needed` at least the pairs with `needed[i]`, into `values[i]` and
/// `witnesses[i]` (each slice one entry per pair).
#[derive(Debug)]
pub struct WitnessQuery<'a> {
    /// The pairs that must be computed (`None`: all).
    pub needed: Option<&'a [bool]>,
    /// The clearances (m).
    pub values: &'a mut [f64],
    /// Where each clearance is attained.
    pub witnesses: &'a mut [Witness],
}

impl<'a> WitnessQuery<'a> {
    /// Every pair into `values` and `witnesses`.
    pub fn all(values: &'a mut [f64], witnesses: &'a mut [Witness]) -> Self {
        WitnessQuery {
            needed: None,
            values,
            witnesses,
        }
    }

    /// Stores pair `i`'s clearance `d` (its distance, point and normal) as attained on `frame`.
    pub fn write(&mut self, i: usize, frame: usize, d: &CapsuleDistance) {
        self.values[i] = d.distance;
        self.witnesses[i] = Witness {
            frame,
            point: d.point,
            normal: d.normal,
        };
    }
}

/// A [`ClearanceModel`] that also reports each pair's [`Witness`]. The repeller gradients then
/// reuse the value pass (∂c/∂q = nᵀ J at the stored witness) instead of computing every distance
/// a second time, and only for the pairs whose gradient is not exactly zero.
pub trait WitnessClearance: ClearanceModel {
    /// Writes `q.values[i]` (as [`ClearanceModel::clearances`]) and `q.witnesses[i]` for every
    /// pair, or, with `q.needed`, at least for the pairs with `needed[i]` (the other entries may be
    /// left as they are; a model that cannot select writes them all).
    fn clearances_with_witnesses(&self, kin: &Kinematics, q: WitnessQuery<'_>);

    /// The frame whose pose alone determines pair `i`'s value and witness, when there is one
    /// (`None`, the default, makes no such promise). Lets the constraint evaluation reuse a
    /// pair's result at every moment-matching point where that frame's pose is bit-identical.
    fn pair_frame(&self, _i: usize) -> Option<usize> {
        None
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
    /// A capsule's rim search is skipped where its lower bound proves it cannot undercut the
    /// running minimum (by `CAPSULE_SKIP_MARGIN_M`), so every value and witness is exactly the
    /// one of the full minimum (`clearances_with_witnesses_reference` in the tests). With
    /// `needed`, every link that has a needed pair is computed (all of its pairs).
    fn clearances_with_witnesses(&self, kin: &Kinematics, q: WitnessQuery<'_>) {
        self.witness_pass(kin, q);
    }

    /// Link `l`'s pairs depend on the pose of the link's frame only.
    fn pair_frame(&self, i: usize) -> Option<usize> {
        let (l, _) = self.pair(i);
        Some(self.geometry().links[l].frame)
    }
}

impl ArmClearance {
    /// The witness pass over every link, or only over links with a needed pair.
    fn witness_pass(&self, kin: &Kinematics, mut q: WitnessQuery<'_>) {
        let needed = q.needed;
        let n_obs = self.obstacles().len();
        let placeholder = Capsule {
            a: Vector3::zeros(),
            b: Vector3::zeros(),
            radius: 0.0,
        };
        let mut world = [placeholder; MAX_CAPSULES_PER_LINK];
        for (slot, &l) in self.links().iter().enumerate() {
            if needed.is_some_and(|n| !n[slot * n_obs..(slot + 1) * n_obs].iter().any(|&b| b)) {
                continue;
            }
            let link = &self.geometry().links[l];
            let pose = &kin.frames[link.frame];
            for (w, c) in world.iter_mut().zip(&link.capsules) {
                // `Capsule::transformed`, inlined (the same operations).
                *w = Capsule {
                    a: pose.rotation * c.a + pose.translation.vector,
                    b: pose.rotation * c.b + pose.translation.vector,
                    radius: c.radius,
                };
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
                    match n_caps {
                        1 => nearest_of_one(&world[0], &axes[0], cyl),
                        2 => nearest_of_two(world, &axes[..2], cyl),
                        _ => nearest_capsule_to_cylinder(world, &axes[..n_caps], cyl),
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
                q.write(i, link.frame, &best);
            }
        }
    }
}

/// The capsule of `world` nearest `cylinder` (the first of equally near ones), with witness:
/// exactly the one of the plain minimum over the capsules in order, computed with less work.
/// Every capsule's side probe first (independent arithmetic the processor overlaps); the exact
/// probes' values and the closed-form cap cases are compared first, then the rim searches run
/// in the order of their lower bounds, each only while its bound is below the running minimum
/// by `CAPSULE_SKIP_MARGIN_M` (a skipped capsule provably is not the minimum, so the order
/// cannot change the winner; ties go to the lower index as in the plain minimum). Only the
/// winner's normal is built for a side case. With a NaN anywhere, the capsules are taken in
/// order as the plain minimum does (a NaN there is kept if first and never replaces).
#[inline]
fn nearest_capsule_to_cylinder(
    world: &[Capsule],
    axes: &[AxisXy],
    cyl: &Cylinder,
) -> CapsuleDistance {
    let n_caps = world.len();
    let mut sides = [CylinderSide::default(); MAX_CAPSULES_PER_LINK];
    for (side, axis) in sides.iter_mut().zip(axes) {
        *side = CylinderSide::probe(axis, cyl);
    }
    let mut best_value = f64::INFINITY;
    let mut best_c = usize::MAX;
    let mut best = None;
    // The rim searches still to run: (lower bound, capsule, search).
    let mut pending: [Option<(f64, usize, RimSearch)>; MAX_CAPSULES_PER_LINK] =
        [None; MAX_CAPSULES_PER_LINK];
    let mut n_pending = 0;
    let mut nan = false;
    for (c, (cap, side)) in world.iter().zip(&sides[..n_caps]).enumerate() {
        let (value, candidate) = if side.is_exact_for(cyl) {
            (side.value(cap.radius, cyl), CylinderCandidate::Side(c))
        } else {
            match BeyondSide::prepare(cap, cyl, side) {
                BeyondSide::Cap(r) => (r.distance, CylinderCandidate::Full(r)),
                BeyondSide::Rim(search) => {
                    let lower = search.lower_bound(cap.radius);
                    nan |= lower.is_nan();
                    pending[n_pending] = Some((lower, c, search));
                    n_pending += 1;
                    continue;
                }
            }
        };
        nan |= value.is_nan();
        if best.is_none() || value < best_value || (c < best_c && value <= best_value) {
            (best_value, best_c, best) = (value, c, Some(candidate));
        }
    }
    if nan {
        return nearest_capsule_in_order(world, &sides[..n_caps], cyl);
    }
    let pending = &mut pending[..n_pending];
    // Nearest bound first (insertion sort of at most MAX_CAPSULES_PER_LINK entries).
    for i in 1..pending.len() {
        let mut j = i;
        while j > 0 && key(&pending[j]) < key(&pending[j - 1]) {
            pending.swap(j, j - 1);
            j -= 1;
        }
    }
    for entry in pending.iter() {
        let (lower, c, search) = entry.expect("every pending entry is set");
        if best.is_some() && lower >= best_value + CAPSULE_SKIP_MARGIN_M {
            // The bounds are sorted: no later capsule can be nearer either.
            break;
        }
        let r = search.run(world[c].radius, cyl);
        if r.distance.is_nan() {
            return nearest_capsule_in_order(world, &sides[..n_caps], cyl);
        }
        if best.is_none() || r.distance < best_value || (c < best_c && r.distance <= best_value) {
            (best_value, best_c, best) = (r.distance, c, Some(CylinderCandidate::Full(r)));
        }
    }
    match best.expect("every capsule is a candidate or bounded") {
        CylinderCandidate::Side(c) => sides[c].distance(&world[c], cyl),
        CylinderCandidate::Full(r) => r,
    }
}

/// The sort key of a pending rim search: its lower bound.
fn key(entry: &Option<(f64, usize, RimSearch)>) -> f64 {
    entry.map_or(f64::INFINITY, |e| e.0)
}

/// [`nearest_capsule_to_cylinder`] with the capsules in order (the first always a candidate, a
/// later one only when strictly nearer), given their probes: the fallback where a value or
/// bound is NaN.
fn nearest_capsule_in_order(
    world: &[Capsule],
    sides: &[CylinderSide],
    cyl: &Cylinder,
) -> CapsuleDistance {
    let mut best_value = f64::INFINITY;
    let mut best = None;
    for (c, (cap, side)) in world.iter().zip(sides).enumerate() {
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
        // The first capsule always; a later one only when strictly nearer (a NaN never
        // replaces).
        if c == 0 || value < best_value {
            best_value = value;
            best = Some(candidate);
        }
    }
    match best.expect("the first capsule is always a candidate") {
        CylinderCandidate::Side(c) => sides[c].distance(&world[c], cyl),
        CylinderCandidate::Full(r) => r,
    }
}

/// One capsule's case against a cylinder in [`nearest_of_two`]: its value known (an exact
/// side probe, with the probe for the normal, or the closed-form cap case), or a rim search
/// still to run with its lower bound.
enum Case {
    Side(f64, CylinderSide),
    Cap(CapsuleDistance),
    Rim(f64, RimSearch),
}

impl Case {
    #[inline(always)]
    fn of(cap: &Capsule, axis: &AxisXy, cyl: &Cylinder) -> Case {
        let side = CylinderSide::probe(axis, cyl);
        if side.is_exact_for(cyl) {
            return Case::Side(side.value(cap.radius, cyl), side);
        }
        match BeyondSide::prepare(cap, cyl, &side) {
            BeyondSide::Cap(r) => Case::Cap(r),
            BeyondSide::Rim(search) => Case::Rim(search.lower_bound(cap.radius), search),
        }
    }

    /// The value and witness, running the search if it is still to run.
    #[inline(always)]
    fn resolve(self, cap: &Capsule, cyl: &Cylinder) -> CapsuleDistance {
        match self {
            Case::Side(_, side) => side.distance(cap, cyl),
            Case::Cap(r) => r,
            Case::Rim(_, search) => search.run(cap.radius, cyl),
        }
    }
}

/// [`nearest_capsule_to_cylinder`] of a link with one capsule: its distance.
#[inline(always)]
fn nearest_of_one(cap: &Capsule, axis: &AxisXy, cyl: &Cylinder) -> CapsuleDistance {
    Case::of(cap, axis, cyl).resolve(cap, cyl)
}

/// [`nearest_capsule_to_cylinder`] of a link with two capsules, case by case: where both rim
/// searches are to run, the one with the lower bound runs first, and the other only when its
/// bound is below that result by `CAPSULE_SKIP_MARGIN_M`; the winner is capsule 1 exactly when
/// it is strictly nearer (the plain minimum's rule, NaN included: a NaN never replaces, and a
/// NaN value or bound makes every comparison false, so nothing is skipped on it).
#[inline(always)]
fn nearest_of_two(world: &[Capsule], axes: &[AxisXy], cyl: &Cylinder) -> CapsuleDistance {
    let (c0, c1) = (&world[0], &world[1]);
    let k0 = Case::of(c0, &axes[0], cyl);
    let k1 = Case::of(c1, &axes[1], cyl);
    let known = |k: &Case| match k {
        Case::Side(v, _) => Some(*v),
        Case::Cap(r) => Some(r.distance),
        Case::Rim(..) => None,
    };
    match (known(&k0), known(&k1)) {
        (Some(v0), Some(v1)) => {
            if v1 < v0 {
                k1.resolve(c1, cyl)
            } else {
                k0.resolve(c0, cyl)
            }
        }
        (Some(v0), None) => {
            let Case::Rim(lower1, search1) = k1 else {
                unreachable!("capsule 1's case is a rim search")
            };
            if lower1 >= v0 + CAPSULE_SKIP_MARGIN_M {
                return k0.resolve(c0, cyl);
            }
            let r1 = search1.run(c1.radius, cyl);
            if r1.distance < v0 {
                r1
            } else {
                k0.resolve(c0, cyl)
            }
        }
        (None, Some(v1)) => {
            let Case::Rim(lower0, search0) = k0 else {
                unreachable!("capsule 0's case is a rim search")
            };
            if lower0 >= v1 + CAPSULE_SKIP_MARGIN_M {
                return k1.resolve(c1, cyl);
            }
            let r0 = search0.run(c0.radius, cyl);
            if v1 < r0.distance {
                k1.resolve(c1, cyl)
            } else {
                r0
            }
        }
        (None, None) => {
            let (Case::Rim(lower0, search0), Case::Rim(lower1, search1)) = (k0, k1) else {
                unreachable!("both cases are rim searches")
            };
            if lower1 < lower0 {
                // Capsule 1 first; capsule 0 only where its bound does not rule it out.
                let r1 = search1.run(c1.radius, cyl);
                if lower0 >= r1.distance + CAPSULE_SKIP_MARGIN_M {
                    return r1;
                }
                let r0 = search0.run(c0.radius, cyl);
                if r1.distance < r0.distance { r1 } else { r0 }
            } else {
                let r0 = search0.run(c0.radius, cyl);
                if lower1 >= r0.distance + CAPSULE_SKIP_MARGIN_M {
                    return r0;
                }
                let r1 = search1.run(c1.radius, cyl);
                if r1.distance < r0.distance { r1 } else { r0 }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::distance_capsule_cylinder;
    use rand::{Rng, SeedableRng};

    /// The plain minimum: every capsule's full distance, the first strict minimum kept.
    fn plain(world: &[Capsule], cyl: &Cylinder) -> CapsuleDistance {
        let mut best = distance_capsule_cylinder(&world[0], cyl);
        for cap in &world[1..] {
            let r = distance_capsule_cylinder(cap, cyl);
            if r.distance < best.distance {
                best = r;
            }
        }
        best
    }

    fn assert_same(a: &CapsuleDistance, b: &CapsuleDistance, what: &str) {
        assert_eq!(a.distance.to_bits(), b.distance.to_bits(), "{what}");
        for k in 0..3 {
            assert_eq!(a.point[k].to_bits(), b.point[k].to_bits(), "{what}");
            assert_eq!(a.normal[k].to_bits(), b.normal[k].to_bits(), "{what}");
        }
    }

    /// The one-, two- and many-capsule paths against the plain minimum on random links near a
    /// finite or unbounded cylinder (many above its top: rim searches), bit for bit, with the
    /// skip and reordering branches of the two-capsule path counted so the test sees them.
    #[test]
    fn nearest_capsule_paths_are_bit_identical_to_the_plain_minimum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        // Two rims with the second's bound lower; two rims, one skipped; a known value and a rim.
        let mut n_reordered = 0;
        let mut n_skipped = 0;
        let mut n_mixed = 0;
        for case in 0..6000 {
            let z_max = if case % 7 == 0 {
                f64::INFINITY
            } else {
                rng.random_range(0.1..0.5)
            };
            let cyl = Cylinder {
                x: rng.random_range(-0.2..0.2),
                y: rng.random_range(-0.2..0.2),
                z_min: if case % 5 == 0 {
                    f64::NEG_INFINITY
                } else {
                    0.0
                },
                z_max,
                radius: rng.random_range(0.02..0.1),
            };
            // A link frame near the cylinder, its capsules within 0.2 m of it.
            let top = if z_max.is_finite() { z_max } else { 0.4 };
            let origin = Vector3::new(
                cyl.x + rng.random_range(-0.3..0.3),
                cyl.y + rng.random_range(-0.3..0.3),
                top + rng.random_range(-0.2..0.25),
            );
            let n = 1 + case % MAX_CAPSULES_PER_LINK;
            let mut world = Vec::with_capacity(n);
            for _ in 0..n {
                let mut end = || {
                    origin
                        + Vector3::new(
                            rng.random_range(-0.12..0.12),
                            rng.random_range(-0.12..0.12),
                            rng.random_range(-0.12..0.12),
                        )
                };
                let (a, b) = (end(), end());
                world.push(Capsule {
                    a,
                    b,
                    radius: rng.random_range(0.01..0.08),
                });
            }
            let axes: Vec<AxisXy> = world.iter().map(AxisXy::new).collect();
            let expected = plain(&world, &cyl);
            let what = format!("case {case}: {world:?} {cyl:?}");
            match n {
                1 => assert_same(&nearest_of_one(&world[0], &axes[0], &cyl), &expected, &what),
                2 => {
                    assert_same(&nearest_of_two(&world, &axes, &cyl), &expected, &what);
                    let k0 = Case::of(&world[0], &axes[0], &cyl);
                    let k1 = Case::of(&world[1], &axes[1], &cyl);
                    match (&k0, &k1) {
                        (Case::Rim(l0, s0), Case::Rim(l1, s1)) => {
                            n_reordered += usize::from(l1 < l0);
                            // Whether the second search is skipped after the first ran.
                            let (first, other) = if l1 < l0 {
                                (s1.run(world[1].radius, &cyl), *l0)
                            } else {
                                (s0.run(world[0].radius, &cyl), *l1)
                            };
                            n_skipped +=
                                usize::from(other >= first.distance + CAPSULE_SKIP_MARGIN_M);
                        }
                        (Case::Rim(..), _) | (_, Case::Rim(..)) => n_mixed += 1,
                        _ => {}
                    }
                }
                _ => {}
            }
            // The general path serves every count.
            assert_same(
                &nearest_capsule_to_cylinder(&world, &axes, &cyl),
                &expected,
                &what,
            );
        }
        assert!(
            n_reordered > 50 && n_skipped > 50 && n_mixed > 50,
            "{n_reordered} reordered, {n_skipped} skipped, {n_mixed} mixed"
        );
    }
}
