//! The lane kernels of the step gradients: a frame origin's Jacobian and every dof's axis
//! quantities by lane (one lane per dof), the periodic repeller gradient, and which points share
//! a pair's value (`pair_reps`, `pair_period`). Every kernel performs the reference's floating-
//! point operations in its order, lane by lane.

use super::super::kinds::WitnessClearance;
use super::super::moment::MomentPoints;
use super::Scratch;
use crate::robot::Kinematics;

/// Gradient lanes of the periodic repeller gradient: chains up to this many dofs use it.
pub(super) const LANES: usize = 8;

/// The dof quantities of one point that a periodic pair's gradient needs, one lane per dof
/// (zero past the chain's dofs), so that the terms of every dof are computed together.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct DofLanes {
    /// x, y, z of every dof's world axis a_k.
    pub(super) axis: [[f64; LANES]; 3],
    /// x, y, z of o_k × a_k.
    pub(super) oxa: [[f64; LANES]; 3],
    /// The point's offsets u_k.
    pub(super) u: [f64; LANES],
}

/// One point's Jacobian columns of a frame origin and its offsets, one lane per dof (zero past
/// the chain's dofs).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct JacobianLanes {
    /// x, y, z of every column ∂p/∂q_k.
    pub(super) col: [[f64; LANES]; 3],
    /// The point's offsets u_k.
    pub(super) u: [f64; LANES],
}

/// What [`periodic_pair_gradient`] needs of one pair besides the buffers.
pub(super) struct PairTerms<'a> {
    /// The pair and its row among the Cartesian constraints.
    pub(super) i: usize,
    pub(super) c: usize,
    pub(super) n_pairs: usize,
    /// Its period P over the points.
    pub(super) period: usize,
    /// ∂F/∂E and 2 ∂F/∂V.
    pub(super) a_mean: f64,
    pub(super) a_var: f64,
    /// E of its clearance.
    pub(super) e: f64,
    pub(super) dof_frames: &'a [usize],
    pub(super) sigma: &'a [f64],
    pub(super) points: &'a MomentPoints,
}

/// ∂F/∂μ and ∂F/∂log σ of a pair whose value and witness repeat with period P over the points
/// (revolute dofs with sorted frames, equal weights, ≤ [`LANES`] dofs): the terms of its first
/// P points are computed once, all dofs at once, summed and scaled by np / P. Every term is
/// computed with the reference's operations in its order (bit-identical terms); only the order
/// of the sum differs from the point-by-point assembly (within `prec::PERIODIC_SUM_ROUNDING`).
pub(super) fn periodic_pair_gradient(
    pt: PairTerms<'_>,
    weights: &[f64],
    sc: &mut Scratch,
) -> ([f64; LANES], [f64; LANES]) {
    let nd = pt.sigma.len();
    let np = weights.len();
    let vals = &sc.values[pt.c * np..(pt.c + 1) * np];
    let frame = sc.witnesses[pt.i].frame;
    let uniform = (0..pt.period).all(|r| sc.witnesses[r * pt.n_pairs + pt.i].frame == frame);
    sc.lane_terms.clear();
    sc.lane_terms
        .resize(pt.period, ([0.0; LANES], [0.0; LANES]));
    if uniform && sc.dof_lanes.len() >= pt.period {
        // Every dof's term at once; the lanes of dofs that do not move the witness (from nk
        // on) are set to the reference's untouched +0 after the sums.
        let mut sigma_lanes = [0.0; LANES];
        sigma_lanes[..nd].copy_from_slice(pt.sigma);
        for (r, ((tg, tl), d)) in sc.lane_terms.iter_mut().zip(&sc.dof_lanes).enumerate() {
            let w = &sc.witnesses[r * pt.n_pairs + pt.i];
            let p = w.point.cross(&w.normal);
            let n = w.normal;
            let a = weights[r] * (pt.a_mean + pt.a_var * (vals[r] - pt.e));
            *tg = lane_terms_of(d, &[p.x, p.y, p.z], &[n.x, n.y, n.z], a);
            *tl = std::array::from_fn(|k| tg[k] * d.u[k] * sigma_lanes[k]);
        }
        let nk = pt.dof_frames.partition_point(|&f| f <= frame);
        let (mut gm, mut gl) = if nk <= 4 {
            accumulate_periodic::<4>(&sc.lane_terms, np)
        } else {
            accumulate_periodic::<LANES>(&sc.lane_terms, np)
        };
        gm[nk..].fill(0.0);
        gl[nk..].fill(0.0);
        return (gm, gl);
    }
    for (r, (tg, tl)) in sc.lane_terms.iter_mut().enumerate() {
        let w = sc.witnesses[r * pt.n_pairs + pt.i];
        let nk = pt.dof_frames.partition_point(|&f| f <= w.frame);
        let pxn = w.point.cross(&w.normal);
        let a = weights[r] * (pt.a_mean + pt.a_var * (vals[r] - pt.e));
        let u = &pt.points.offset(r)[..nd];
        let axes = &sc.kins[r].axes[..nd];
        let oxa = &sc.origin_x_axis[r * nd..(r + 1) * nd];
        for k in 0..nk {
            let g = a * (axes[k].dot(&pxn) + oxa[k].dot(&w.normal));
            tg[k] = g;
            tl[k] = g * u[k] * pt.sigma[k];
        }
    }
    accumulate_periodic::<LANES>(&sc.lane_terms, np)
}

/// a (dir · J_k) of every lane k, the dot product summed as nalgebra's.
pub(super) fn directional_lanes(l: &JacobianLanes, dir: &[f64; 3], a: f64) -> [f64; LANES] {
    let mut out = [0.0; LANES];
    for (k, o) in out.iter_mut().enumerate() {
        *o = a * (dir[0] * l.col[0][k] + dir[1] * l.col[1][k] + dir[2] * l.col[2][k]);
    }
    out
}

/// a (a_k · (p × n) + (o_k × a_k) · n) of every lane k, each dot product summed as nalgebra's
/// (`pxn` = p × n).
fn lane_terms_of(d: &DofLanes, pxn: &[f64; 3], n: &[f64; 3], a: f64) -> [f64; LANES] {
    let mut out = [0.0; LANES];
    for (k, o) in out.iter_mut().enumerate() {
        let dc = (d.axis[0][k] * pxn[0] + d.axis[1][k] * pxn[1] + d.axis[2][k] * pxn[2])
            + (d.oxa[0][k] * n[0] + d.oxa[1][k] * n[1] + d.oxa[2][k] * n[2]);
        *o = a * dc;
    }
    out
}

/// Σ over the points of the representative's terms, every lane at once: the P terms summed once
/// and scaled by np / P (a power of two for the corner set, so the scaling is exact). Equal to
/// the point-by-point sum up to rounding (the reference adds the P terms np / P times over; the
/// tests bound the difference by `prec::PERIODIC_SUM_ROUNDING`). Only the first `N` lanes are
/// summed (the others stay 0): `N` = 4 serves pairs moved by at most four dofs at half the cost.
fn accumulate_periodic<const N: usize>(
    lane_terms: &[([f64; LANES], [f64; LANES])],
    np: usize,
) -> ([f64; LANES], [f64; LANES]) {
    let period = lane_terms.len();
    let (mut gm, mut gl) = ([0.0; LANES], [0.0; LANES]);
    for (tg, tl) in lane_terms {
        for k in 0..N.min(LANES) {
            gm[k] += tg[k];
            gl[k] += tl[k];
        }
    }
    // np is a multiple of the period (`pair_periods` checks it).
    let repeats = (np / period.max(1)) as f64;
    for k in 0..N.min(LANES) {
        gm[k] *= repeats;
        gl[k] *= repeats;
    }
    (gm, gl)
}

/// [`super::StepConstraints::pair_period`] from the representatives.
pub(super) fn pair_periods(
    reps: &[usize],
    points: &MomentPoints,
    template: &Kinematics,
) -> Vec<usize> {
    let (np, nd) = (points.n_points(), points.n_dofs);
    let dof_frames = &template.dof_frames[..nd];
    let applies = nd <= LANES
        && !template.prismatic[..nd].contains(&true)
        && dof_frames.windows(2).all(|f| f[0] <= f[1])
        && points
            .weights
            .iter()
            .all(|w| w.to_bits() == points.weights[0].to_bits());
    if !applies || np == 0 {
        return vec![0; reps.len() / np.max(1)];
    }
    reps.chunks_exact(np)
        .map(|row| {
            let period = (0..np).find(|&s| row[s] != s).unwrap_or(np);
            if np % period == 0 && (0..np).all(|s| row[s] == s % period) {
                period
            } else {
                0
            }
        })
        .collect()
}

/// [`super::StepConstraints::pair_reps`]: for every pair whose frame the model names, and every point,
/// the first point with bit-identical offsets on the dofs that move that frame (itself when
/// none is earlier); empty when no pair has a named frame.
pub(super) fn pair_representatives(
    model: &(dyn WitnessClearance + Send + Sync),
    points: &MomentPoints,
    template: &Kinematics,
) -> Vec<usize> {
    let (np, nd, n_pairs) = (points.n_points(), points.n_dofs, model.n_pairs());
    let n_frames = template.frames.len();
    let frames: Vec<Option<usize>> = (0..n_pairs)
        .map(|i| model.pair_frame(i).filter(|&f| f < n_frames))
        .collect();
    if frames.iter().all(Option::is_none) {
        return Vec::new();
    }
    let mut by_frame: std::collections::HashMap<usize, Vec<usize>> = Default::default();
    let mut reps = Vec::with_capacity(n_pairs * np);
    for f in &frames {
        match f {
            None => reps.extend(0..np),
            Some(f) => {
                let row = by_frame.entry(*f).or_insert_with(|| {
                    let moving: Vec<usize> =
                        (0..nd).filter(|&k| template.dof_frames[k] <= *f).collect();
                    let key = |s: usize| -> Vec<u64> {
                        moving
                            .iter()
                            .map(|&k| points.offset(s)[k].to_bits())
                            .collect()
                    };
                    let mut first: std::collections::HashMap<Vec<u64>, usize> = Default::default();
                    (0..np).map(|s| *first.entry(key(s)).or_insert(s)).collect()
                });
                reps.extend_from_slice(row);
            }
        }
    }
    reps
}
