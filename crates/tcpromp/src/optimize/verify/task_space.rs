//! The task-space problems' constraints checked on sampled points ([`TaskSpaceConstraints`]):
//! ranges, repellers, walls and waypoints of ref. \[22\]'s 2-D problems.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | x_t | sampled point of step t | lo < x < hi, ‖x − c‖ ≥ r, nᵀx ≤ b, ‖x − p‖ ≤ d |

use super::*;
use crate::optimize::task_space::constraints::MAX_DIMS;

/// One constraint of a task-space step, as checked on samples.
#[derive(Debug, Clone)]
enum TaskItem {
    Range { dim: usize, lo: f64, hi: f64 },
    Repeller { center: Vec<f64>, radius_sq: f64 },
    Wall { normal: Vec<f64>, offset: f64 },
    Waypoint { point: Vec<f64>, tolerance_sq: f64 },
}

/// The constraints of a [`TaskSpaceProblem`](crate::optimize::task_space::TaskSpaceProblem) at every step,
/// in the order and with the labels and α of its `step_sets` (ranges, repellers, walls,
/// waypoints): a point holds a range when lo < x < hi, a repeller when ‖x − c‖ ≥ r, a wall when
/// nᵀx ≤ b, a waypoint when ‖x − p‖ ≤ d.
pub struct TaskSpaceConstraints {
    n_dims: usize,
    items: Vec<Vec<TaskItem>>,
    descriptions: Vec<StepDescription>,
}

impl TaskSpaceConstraints {
    /// The constraints of `problem` (its ranges from its prior).
    pub fn new(problem: &crate::optimize::task_space::TaskSpaceProblem) -> Self {
        let f = &problem.file;
        let ranges = problem.prior_ranges();
        let alpha = crate::optimize::ALPHA;
        let mut items = Vec::with_capacity(problem.n_steps());
        let mut descriptions = Vec::with_capacity(problem.n_steps());
        for (t, range_t) in ranges.iter().enumerate() {
            let mut it = Vec::new();
            let mut d = StepDescription {
                labels: Vec::new(),
                kinds: Vec::new(),
                alpha: Vec::new(),
            };
            let mut push = |item: TaskItem, label: String, kind, a: f64| {
                it.push(item);
                d.labels.push(label);
                d.kinds.push(kind);
                d.alpha.push(a);
            };
            if problem.range_constraints {
                for (k, &(lo, hi)) in range_t.iter().enumerate() {
                    push(
                        TaskItem::Range { dim: k, lo, hi },
                        format!("range x{k}"),
                        ConstraintKind::Range,
                        alpha,
                    );
                }
            }
            for (i, r) in f.repellers.iter().enumerate() {
                push(
                    TaskItem::Repeller {
                        center: r.center.clone(),
                        radius_sq: r.radius * r.radius,
                    },
                    format!("repeller {i}"),
                    ConstraintKind::Repeller,
                    problem.repeller_alpha(),
                );
            }
            for (i, w) in f.walls.iter().enumerate() {
                push(
                    TaskItem::Wall {
                        normal: w.normal.clone(),
                        offset: w.offset,
                    },
                    format!("wall {i}"),
                    ConstraintKind::Wall,
                    alpha,
                );
            }
            for (i, w) in f.waypoints.iter().enumerate() {
                if w.step == t {
                    push(
                        TaskItem::Waypoint {
                            point: w.point.clone(),
                            tolerance_sq: w.tolerance * w.tolerance,
                        },
                        format!("waypoint {i}"),
                        ConstraintKind::Waypoint,
                        alpha,
                    );
                }
            }
            items.push(it);
            descriptions.push(d);
        }
        Self {
            n_dims: problem.n_dims(),
            items,
            descriptions,
        }
    }
}

/// buf = Σ_k (x_k − c_k)² (`squared`) or Σ_k c_k x_k; plain slice loops, so they vectorise.
fn fill(buf: &mut [f64], x: &[&[f64]], coef: &[f64], squared: bool) {
    for (k, (xk, &ck)) in x.iter().zip(coef).enumerate() {
        let xk = &xk[..buf.len()];
        match (squared, k == 0) {
            (true, true) => buf
                .iter_mut()
                .zip(xk)
                .for_each(|(s, v)| *s = (v - ck) * (v - ck)),
            (true, false) => buf
                .iter_mut()
                .zip(xk)
                .for_each(|(s, v)| *s += (v - ck) * (v - ck)),
            (false, true) => buf.iter_mut().zip(xk).for_each(|(s, v)| *s = ck * v),
            (false, false) => buf.iter_mut().zip(xk).for_each(|(s, v)| *s += ck * v),
        }
    }
}

/// (min, max) of `v` with eight independent lanes, so the comparisons pipeline and vectorise.
/// The accumulator is the first operand of each comparison (`lo < x ? lo : x`, the form of
/// x86's `minpd lo, x`), so the minimum and maximum update their registers in place.
fn min_max(v: &[f64]) -> (f64, f64) {
    let mut lo = [f64::INFINITY; 8];
    let mut hi = [f64::NEG_INFINITY; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for i in 0..8 {
            lo[i] = if lo[i] < c[i] { lo[i] } else { c[i] };
            hi[i] = if hi[i] > c[i] { hi[i] } else { c[i] };
        }
    }
    for (i, &x) in rest.iter().enumerate() {
        lo[i] = if lo[i] < x { lo[i] } else { x };
        hi[i] = if hi[i] > x { hi[i] } else { x };
    }
    (
        lo.iter().copied().fold(f64::INFINITY, f64::min),
        hi.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}

/// True when `item` holds at every point of the box [lo, hi].
fn holds_on_box(item: &TaskItem, lo: &[f64], hi: &[f64]) -> bool {
    let corners = || lo.iter().zip(hi);
    match item {
        TaskItem::Range { dim, lo: a, hi: b } => lo[*dim] > *a && hi[*dim] < *b,
        TaskItem::Repeller { center, radius_sq } => {
            // Squared distance from the centre to the box's nearest point.
            let d2: f64 = corners()
                .zip(center)
                .map(|((l, h), c)| (l - c).max(0.0).max(c - h).powi(2))
                .sum();
            d2 >= *radius_sq
        }
        TaskItem::Wall { normal, offset } => {
            let top: f64 = corners()
                .zip(normal)
                .map(|((l, h), n)| (n * l).max(n * h))
                .sum();
            top <= *offset
        }
        TaskItem::Waypoint {
            point,
            tolerance_sq,
        } => {
            let far: f64 = corners()
                .zip(point)
                .map(|((l, h), p)| (l - p).powi(2).max((h - p).powi(2)))
                .sum();
            far <= *tolerance_sq
        }
    }
}

/// Counts the points with `lo ≤ v ≤ hi` (strict bounds when `strict`) into `holds` and sets
/// `bit` in `violated` for the others; branch-free, so it vectorises.
fn tally(
    values: &[f64],
    lo: f64,
    hi: f64,
    strict: bool,
    bit: u64,
    holds: &mut u64,
    violated: &mut [u64],
) {
    let values = &values[..violated.len()];
    // 64-bit lanes throughout (the width of an f64 comparison), so nothing is repacked.
    let mut n = 0u64;
    if strict {
        for (m, &v) in violated.iter_mut().zip(values) {
            let ok = u64::from((lo < v) & (v < hi));
            n += ok;
            *m |= bit & (ok ^ 1).wrapping_neg();
        }
    } else {
        for (m, &v) in violated.iter_mut().zip(values) {
            let ok = u64::from((lo <= v) & (v <= hi));
            n += ok;
            *m |= bit & (ok ^ 1).wrapping_neg();
        }
    }
    *holds += n;
}

impl SampledConstraints for TaskSpaceConstraints {
    fn n_dofs(&self) -> usize {
        self.n_dims
    }

    fn describe(&self, t: usize) -> &StepDescription {
        &self.descriptions[t]
    }

    fn check(&self, t: usize, x: &[&[f64]], holds: &mut [u64], violated: &mut [u64]) {
        BUF.with_borrow_mut(|buf| {
            // Every use overwrites what it reads ([`fill`]), so the buffer is only grown.
            if buf.len() < violated.len() {
                buf.resize(violated.len(), 0.0);
            }
            self.check_with(t, x, holds, violated, &mut buf[..violated.len()]);
        });
    }
}

thread_local! {
    /// [`TaskSpaceConstraints::check`]'s value buffer, one per thread, reused from call to call.
    static BUF: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl TaskSpaceConstraints {
    /// [`SampledConstraints::check`] with a buffer of one value per point.
    fn check_with(
        &self,
        t: usize,
        x: &[&[f64]],
        holds: &mut [u64],
        violated: &mut [u64],
        buf: &mut [f64],
    ) {
        let b_n = violated.len();
        // The batch's bounding box: a constraint that holds on the whole box holds at every
        // point of the batch, which is then counted without a pass over the points (exact; most
        // obstacles are far from most steps' samples).
        let n = self.n_dims;
        let (mut lo, mut hi) = ([0.0; MAX_DIMS], [0.0; MAX_DIMS]);
        for (k, xk) in x.iter().enumerate().take(n) {
            (lo[k], hi[k]) = min_max(&xk[..b_n]);
        }
        let (lo, hi) = (&lo[..n], &hi[..n]);
        let boxed = lo.iter().chain(hi).all(|v| v.is_finite());
        for ((item, h), kind) in self.items[t]
            .iter()
            .zip(holds.iter_mut())
            .zip(&self.descriptions[t].kinds)
        {
            let bit = kind.bit();
            if boxed && holds_on_box(item, lo, hi) {
                *h += b_n as u64;
                continue;
            }
            match item {
                TaskItem::Range { dim, lo, hi } => {
                    tally(x[*dim], *lo, *hi, true, bit, h, violated);
                }
                TaskItem::Repeller { center, radius_sq } => {
                    fill(buf, x, center, true);
                    tally(buf, *radius_sq, f64::INFINITY, false, bit, h, violated);
                }
                TaskItem::Wall { normal, offset } => {
                    fill(buf, x, normal, false);
                    tally(buf, f64::NEG_INFINITY, *offset, false, bit, h, violated);
                }
                TaskItem::Waypoint {
                    point,
                    tolerance_sq,
                } => {
                    fill(buf, x, point, true);
                    tally(
                        buf,
                        f64::NEG_INFINITY,
                        *tolerance_sq,
                        false,
                        bit,
                        h,
                        violated,
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The eight-lane (min, max) equals the plain fold, for lengths with and without a
    /// remainder and extremes in any lane.
    #[test]
    fn min_max_equals_the_plain_fold() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for len in [1, 7, 8, 9, 64, 511, 512] {
            let v: Vec<f64> = (0..len).map(|_| rng.random_range(-5.0..5.0)).collect();
            let plain = (
                v.iter().copied().fold(f64::INFINITY, f64::min),
                v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            );
            assert_eq!(min_max(&v), plain, "length {len}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Robot constraints.
