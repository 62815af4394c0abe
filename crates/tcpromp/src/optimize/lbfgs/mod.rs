//! The inner minimiser: L-BFGS (Nocedal & Wright, *Numerical Optimization*, Alg. 7.4 two-loop
//! recursion, Alg. 3.5/3.6 strong-Wolfe line search), on a fused value-and-gradient objective.
//!
//! Two back ends solve the same [`Objective`]: this crate's own [`minimize`] / [`minimize_warm`]
//! and argmin 0.11's `LBFGS` with the More–Thuente line search ([`minimize_argmin`]).
//! Measured (`cargo bench -p tcpromp --bench optimize -- algorithm1_segment_like`, 7 dofs,
//! 9 feature steps, load average ≈ 10 on the 2 cores): argmin's per-evaluation overhead does
//! *not* dominate (both cost what the constraint set costs); the own one is the default because
//! [`minimize_warm`] keeps the curvature pairs from one multiplier round to the next and takes a
//! diagonal initial inverse Hessian ([`LbfgsMemory::preconditioned`]), which argmin's executor
//! cannot. With the default (DualNewton) schedule the own L-BFGS needs 148 evaluations (9.2 ms
//! with rayon, every step Converged, Σ KL 0.2465), argmin 1513 (94.6 ms, 6 of 9 steps MaxIters,
//! Σ KL 0.2462); with the paper's schedule (5 iterations × 100 rounds) 5999 evaluations (425 ms,
//! Σ KL 1.92) against 2774 (158 ms, Σ KL 14.85: argmin restarts every round from a
//! steepest-descent step and stalls).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | x | `x` | the parameters (θ in Algorithm 1) |
//! | f(x), ∇f | `value`, `grad` | objective and its gradient |
//! | m | `memory` | number of stored curvature pairs (s, y) |
//! | c₁, c₂ | `C1`, `C2` | sufficient-decrease and curvature constants of the Wolfe conditions |

use std::cell::RefCell;
use std::collections::VecDeque;

mod argmin_adapter;
mod memory;

pub use argmin_adapter::minimize_argmin;
pub use memory::{LbfgsMemory, LbfgsWorkspace};

/// A smooth function with its gradient, evaluated together.
pub trait Objective {
    /// Number of parameters.
    fn dim(&self) -> usize;
    /// Writes ∇f(x) into `grad` (length [`Objective::dim`]) and returns f(x).
    /// A non-finite value means "outside the domain"; the line search then shortens the step.
    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64;
}

/// Why the inner minimiser stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LbfgsStatus {
    /// The gradient or the relative change of f fell below its tolerance.
    Converged,
    /// The iteration budget ran out.
    MaxIters,
    /// No step satisfying the Wolfe conditions was found (usually at the numerical optimum).
    LineSearchFailed,
}

/// Budgets and tolerances of L-BFGS.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LbfgsOptions {
    /// Maximum number of iterations (line searches).
    pub max_iters: usize,
    /// Number of curvature pairs kept.
    pub memory: usize,
    /// Stop when ‖∇f‖∞ ≤ `grad_tol` · max(1, |f|).
    pub grad_tol: f64,
    /// Stop when |f_k − f_{k+1}| ≤ `cost_tol` · max(1, |f_k|).
    pub cost_tol: f64,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        Self {
            max_iters: 200,
            memory: 8,
            grad_tol: 1e-9,
            cost_tol: 1e-12,
        }
    }
}

/// Result of one minimisation.
#[derive(Debug, Clone)]
pub struct LbfgsResult {
    /// The best point found.
    pub x: Vec<f64>,
    /// f at `x`.
    pub value: f64,
    /// Iterations done.
    pub iterations: usize,
    /// Objective evaluations done.
    pub evaluations: usize,
    /// Why it stopped.
    pub status: LbfgsStatus,
}

const C1: f64 = 1e-4;
const C2: f64 = 0.9;
const MAX_LINE_SEARCH_EVALS: usize = 40;

/// Default bound on the evaluations of one line search ([`minimize_warm_with`]): 40 to bracket,
/// then the zoom up to 80 in all.
pub const LINE_SEARCH_EVALUATIONS: usize = 2 * MAX_LINE_SEARCH_EVALS;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// d ← H d by the two-loop recursion (Nocedal & Wright Alg. 7.4), H⁰ = γ·D; `gamma_empty` is γ
/// when no pair is held. The common dimensions (θ of a 1–3-D task-space step, of a 7-dof robot
/// step) run a copy compiled for their length: the same operations in the same order, so the
/// same bits, without the loop overhead of a length known only at run time.
fn two_loop(
    pairs: &VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    inv_diag: Option<&[f64]>,
    d: &mut [f64],
    alpha_buf: &mut [f64],
    gamma_empty: f64,
) {
    let n = d.len();
    let sized = pairs.iter().all(|(s, y, _)| s.len() == n && y.len() == n)
        && inv_diag.is_none_or(|h| h.len() == n);
    match n {
        2 if sized => two_loop_fixed::<2>(pairs, inv_diag, d, alpha_buf, gamma_empty),
        4 if sized => two_loop_fixed::<4>(pairs, inv_diag, d, alpha_buf, gamma_empty),
        6 if sized => two_loop_fixed::<6>(pairs, inv_diag, d, alpha_buf, gamma_empty),
        14 if sized => two_loop_sized(pairs, inv_diag, d, alpha_buf, gamma_empty, 14),
        _ => two_loop_sized(pairs, inv_diag, d, alpha_buf, gamma_empty, usize::MAX),
    }
}

/// [`two_loop`] for vectors of length `N` (every pair and D checked by the caller): the
/// vector is held in a local array and the pairs are read as arrays, over the memory's two
/// contiguous halves; the operations and their order are those of [`two_loop_sized`] (the
/// same [`dot`]), so are the bits.
#[inline(always)]
fn two_loop_fixed<const N: usize>(
    pairs: &VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    inv_diag: Option<&[f64]>,
    d: &mut [f64],
    alpha_buf: &mut [f64],
    gamma_empty: f64,
) {
    let arr = |v: &[f64]| -> [f64; N] {
        let mut a = [0.0; N];
        a.copy_from_slice(&v[..N]);
        a
    };
    let mut v = arr(d);
    let (front, back) = pairs.as_slices();
    let (a_front, a_back) = alpha_buf[..pairs.len()].split_at_mut(front.len());
    // Newest first: the back half, then the front half, each from its end.
    for ((s, y, rho), a_i) in back
        .iter()
        .zip(a_back.iter_mut())
        .rev()
        .chain(front.iter().zip(a_front.iter_mut()).rev())
    {
        let (s, y) = (arr(s), arr(y));
        let a = rho * dot(&s, &v);
        *a_i = a;
        for k in 0..N {
            v[k] -= a * y[k];
        }
    }
    let gamma = pairs.back().map_or(gamma_empty, |(s, y, _)| {
        let (s, y) = (arr(s), arr(y));
        match inv_diag {
            Some(h) => {
                let h = arr(h);
                dot(&s, &y) / y.iter().zip(&h).map(|(yi, hi)| yi * yi * hi).sum::<f64>()
            }
            None => dot(&s, &y) / dot(&y, &y),
        }
    });
    match inv_diag {
        Some(h) => {
            let h = arr(h);
            for k in 0..N {
                v[k] *= gamma * h[k];
            }
        }
        None => v.iter_mut().for_each(|vi| *vi *= gamma),
    }
    let alphas = alpha_buf[..pairs.len()].iter();
    for ((s, y, rho), &a) in front.iter().chain(back).zip(alphas) {
        let (s, y) = (arr(s), arr(y));
        let b = rho * dot(&y, &v);
        for k in 0..N {
            v[k] += (a - b) * s[k];
        }
    }
    d[..N].copy_from_slice(&v);
}

/// [`two_loop`] on the first `n` entries of every vector (`usize::MAX`: all of them, the
/// vectors zipped); inlined where `n` is a constant.
#[inline(always)]
fn two_loop_sized(
    pairs: &VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    inv_diag: Option<&[f64]>,
    d: &mut [f64],
    alpha_buf: &mut [f64],
    gamma_empty: f64,
    n: usize,
) {
    let d = if n == usize::MAX { d } else { &mut d[..n] };
    for (i, (s, y, rho)) in pairs.iter().enumerate().rev() {
        let (s, y) = (part(s, n), part(y, n));
        let a = rho * dot(s, d);
        alpha_buf[i] = a;
        d.iter_mut().zip(y).for_each(|(di, yi)| *di -= a * yi);
    }
    let gamma = pairs.back().map_or(gamma_empty, |(s, y, _)| {
        let (s, y) = (part(s, n), part(y, n));
        match inv_diag {
            Some(h) => {
                dot(s, y)
                    / y.iter()
                        .zip(part(h, n))
                        .map(|(yi, hi)| yi * yi * hi)
                        .sum::<f64>()
            }
            None => dot(s, y) / dot(y, y),
        }
    });
    match inv_diag {
        Some(h) => d
            .iter_mut()
            .zip(part(h, n))
            .for_each(|(di, hi)| *di *= gamma * hi),
        None => d.iter_mut().for_each(|di| *di *= gamma),
    }
    for (i, (s, y, rho)) in pairs.iter().enumerate() {
        let (s, y) = (part(s, n), part(y, n));
        let b = rho * dot(y, d);
        let a = alpha_buf[i];
        d.iter_mut().zip(s).for_each(|(di, si)| *di += (a - b) * si);
    }
}

/// The first `n` entries of `v` (`usize::MAX`: all).
#[inline(always)]
fn part(v: &[f64], n: usize) -> &[f64] {
    if n == usize::MAX { v } else { &v[..n] }
}

/// ‖D^½ g‖∞ (‖g‖∞ without D).
fn scaled_inf_norm(g: &[f64], inv_diag: Option<&[f64]>) -> f64 {
    match inv_diag {
        Some(h) => g
            .iter()
            .zip(h)
            .fold(0.0, |m, (gi, hi)| m.max(gi.abs() * hi.sqrt())),
        None => inf_norm(g),
    }
}

/// Minimises `f` from `x0` with L-BFGS.
///
/// Never panics and never loops without bound: at most `max_iters` iterations of at most
/// 40 evaluations each. A non-finite start value returns at once with `LineSearchFailed`.
pub fn minimize(f: &dyn Objective, x0: &[f64], opts: &LbfgsOptions) -> LbfgsResult {
    minimize_warm(f, x0, opts, &mut LbfgsMemory::default())
}

/// [`minimize`] starting from, and updating, the curvature pairs in `memory`.
pub fn minimize_warm(
    f: &dyn Objective,
    x0: &[f64],
    opts: &LbfgsOptions,
    memory: &mut LbfgsMemory,
) -> LbfgsResult {
    minimize_warm_with(f, x0, opts, memory, LINE_SEARCH_EVALUATIONS)
}

/// [`minimize_warm`] with at most `max_line_search_evaluations` evaluations per line search
/// (at least 1; [`LINE_SEARCH_EVALUATIONS`] in [`minimize_warm`]). A search that runs out
/// accepts the best point of its bracket that met the sufficient decrease, if any (one more
/// evaluation, for its gradient), else it fails ([`LbfgsStatus::LineSearchFailed`]). On a
/// nonsmooth objective a strong-Wolfe zoom can shrink its bracket towards a kink for the whole
/// budget and end with a step of 10⁻¹¹ or none; a small budget ends such a search early.
pub fn minimize_warm_with(
    f: &dyn Objective,
    x0: &[f64],
    opts: &LbfgsOptions,
    memory: &mut LbfgsMemory,
    max_line_search_evaluations: usize,
) -> LbfgsResult {
    let mut ws = LbfgsWorkspace::default();
    let s = minimize_warm_in(f, x0, opts, memory, max_line_search_evaluations, &mut ws);
    LbfgsResult {
        x: std::mem::take(&mut ws.x),
        value: s.value,
        iterations: s.iterations,
        evaluations: s.evaluations,
        status: s.status,
    }
}

/// What [`minimize_warm_in`] returns: [`LbfgsResult`] without the point, which stays in the
/// workspace ([`LbfgsWorkspace::x`]).
#[derive(Debug, Clone, Copy)]
pub struct LbfgsSummary {
    /// f at the point found.
    pub value: f64,
    /// Iterations done.
    pub iterations: usize,
    /// Objective evaluations done.
    pub evaluations: usize,
    /// Why it stopped.
    pub status: LbfgsStatus,
}

/// [`minimize_warm_with`] in the caller's scratch `ws`: the same iterations, bit for bit, and
/// the point found left in [`LbfgsWorkspace::x`]. Once `ws` and `memory` have reached their
/// working size (dimension, number of pairs) it does not allocate.
pub fn minimize_warm_in(
    f: &dyn Objective,
    x0: &[f64],
    opts: &LbfgsOptions,
    memory: &mut LbfgsMemory,
    max_line_search_evaluations: usize,
    ws: &mut LbfgsWorkspace,
) -> LbfgsSummary {
    let budget = max_line_search_evaluations.max(1);
    let n = f.dim();
    if memory.pairs.front().is_some_and(|(s, _, _)| s.len() != n) {
        memory.clear_pairs();
    }
    if memory.inv_diag.as_ref().is_some_and(|h| h.len() != n) {
        memory.inv_diag = None;
    }
    ws.prepare(n, opts.memory.max(memory.pairs.len()).max(1));
    let LbfgsWorkspace {
        x,
        g,
        d,
        alpha_buf,
        x_new,
        g_new,
        s,
        y,
    } = ws;
    x.copy_from_slice(x0);
    let mut fx = f.value_and_gradient(x, g);
    let mut evaluations = 1;
    let summary = |value, iterations, evaluations, status| LbfgsSummary {
        value,
        iterations,
        evaluations,
        status,
    };
    if !fx.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return summary(fx, 0, evaluations, LbfgsStatus::LineSearchFailed);
    }
    for iter in 0..opts.max_iters {
        let inv_diag = memory.inv_diag.as_deref();
        if scaled_inf_norm(g, inv_diag) <= opts.grad_tol * fx.abs().max(1.0) {
            return summary(fx, iter, evaluations, LbfgsStatus::Converged);
        }
        // Two-loop recursion: d = −H g.
        // Without D the first step is scaled to unit length (‖d‖∞ ≤ 1); with D it is the
        // Newton step of the D⁻¹ model.
        let gamma_empty = if inv_diag.is_some() {
            1.0
        } else {
            1.0 / inf_norm(g).max(1.0)
        };
        d.copy_from_slice(g);
        two_loop(&memory.pairs, inv_diag, d, alpha_buf, gamma_empty);
        d.iter_mut().for_each(|di| *di = -*di);
        let mut slope = dot(g, d);
        if slope >= 0.0 || slope.is_nan() {
            // Lost curvature information: restart along the (scaled) steepest descent.
            memory.clear_pairs();
            let inv_diag = memory.inv_diag.as_deref();
            d.copy_from_slice(g);
            two_loop(&memory.pairs, inv_diag, d, alpha_buf, gamma_empty);
            d.iter_mut().for_each(|di| *di = -*di);
            slope = dot(g, d);
        }
        let ls = line_search(f, x, fx, d, slope, budget, x_new, g_new);
        evaluations += ls.evaluations;
        let Some((step, f_new)) = ls.accepted else {
            return summary(fx, iter, evaluations, LbfgsStatus::LineSearchFailed);
        };
        s.iter_mut()
            .zip(d.iter())
            .for_each(|(si, di)| *si = step * di);
        y.iter_mut()
            .zip(g_new.iter().zip(g.iter()))
            .for_each(|(yi, (a, b))| *yi = a - b);
        let sy = dot(s, y);
        if sy > 1e-16 * dot(y, y).sqrt() * dot(s, s).sqrt() && sy > 0.0 {
            memory.push_pair(s, y, 1.0 / sy, opts.memory.max(1));
        }
        let decrease = fx - f_new;
        x.copy_from_slice(x_new);
        g.copy_from_slice(g_new);
        let f_old = fx;
        fx = f_new;
        if decrease.abs() <= opts.cost_tol * f_old.abs().max(1.0) {
            return summary(fx, iter + 1, evaluations, LbfgsStatus::Converged);
        }
    }
    summary(fx, opts.max_iters, evaluations, LbfgsStatus::MaxIters)
}

struct LineSearch {
    accepted: Option<(f64, f64)>,
    evaluations: usize,
}

/// Strong-Wolfe line search (Nocedal & Wright Alg. 3.5 with a bisection/interpolation zoom), at
/// most `budget` evaluations before the fallback to the bracket's best point. On success
/// `x_new`, `g_new` hold the accepted point and its gradient.
#[allow(clippy::too_many_arguments)]
fn line_search(
    f: &dyn Objective,
    x: &[f64],
    f0: f64,
    d: &[f64],
    slope0: f64,
    budget: usize,
    x_new: &mut [f64],
    g_new: &mut [f64],
) -> LineSearch {
    let evaluations = std::cell::Cell::new(0usize);
    let eval = |a: f64, x_new: &mut [f64], g_new: &mut [f64]| -> (f64, f64) {
        x_new
            .iter_mut()
            .zip(x.iter().zip(d))
            .for_each(|(xn, (xi, di))| *xn = xi + a * di);
        let v = f.value_and_gradient(x_new, g_new);
        evaluations.set(evaluations.get() + 1);
        let s = dot(g_new, d);
        if v.is_finite() && s.is_finite() {
            (v, s)
        } else {
            (f64::INFINITY, f64::NAN)
        }
    };
    // The strong curvature condition on the slope s(a) = ∇f(x + a d)ᵀd.
    let curvature_met = |s: f64| s.abs() <= -C2 * slope0;
    let (mut a_prev, mut f_prev, mut s_prev) = (0.0, f0, slope0);
    let mut a = 1.0;
    let mut bracket: Option<(f64, f64, f64, f64, f64, f64)> = None;
    for i in 0..MAX_LINE_SEARCH_EVALS.min(budget) {
        let (fa, sa) = eval(a, x_new, g_new);
        if !fa.is_finite() {
            // Outside the domain: shrink and retry.
            a = 0.5 * (a_prev + a);
            continue;
        }
        if fa > f0 + C1 * a * slope0 || (i > 0 && fa >= f_prev) {
            bracket = Some((a_prev, f_prev, s_prev, a, fa, sa));
            break;
        }
        if curvature_met(sa) {
            return LineSearch {
                accepted: Some((a, fa)),
                evaluations: evaluations.get(),
            };
        }
        if sa >= 0.0 {
            bracket = Some((a, fa, sa, a_prev, f_prev, s_prev));
            break;
        }
        a_prev = a;
        f_prev = fa;
        s_prev = sa;
        a *= 2.0;
    }
    let Some((mut lo, mut f_lo, mut s_lo, mut hi, mut f_hi, _)) = bracket else {
        return LineSearch {
            accepted: None,
            evaluations: evaluations.get(),
        };
    };
    while evaluations.get() < budget {
        // Minimiser of the quadratic through (lo, f_lo, s_lo) and (hi, f_hi), safeguarded.
        let width = hi - lo;
        let denom = 2.0 * (f_hi - f_lo - s_lo * width);
        let mut a = if denom > 0.0 {
            lo - s_lo * width * width / denom
        } else {
            lo + 0.5 * width
        };
        let (lo_b, hi_b) = if lo < hi { (lo, hi) } else { (hi, lo) };
        let margin = 0.1 * (hi_b - lo_b);
        if !(a > lo_b + margin && a < hi_b - margin) {
            a = 0.5 * (lo + hi);
        }
        if (hi_b - lo_b) <= 1e-14 * hi_b.abs().max(1e-14) {
            break;
        }
        let (fa, sa) = eval(a, x_new, g_new);
        if !fa.is_finite() || fa > f0 + C1 * a * slope0 || fa >= f_lo {
            hi = a;
            f_hi = if fa.is_finite() { fa } else { f64::MAX };
        } else {
            if curvature_met(sa) {
                return LineSearch {
                    accepted: Some((a, fa)),
                    evaluations: evaluations.get(),
                };
            }
            if sa * (hi - lo) >= 0.0 {
                hi = lo;
                f_hi = f_lo;
            }
            lo = a;
            f_lo = fa;
            s_lo = sa;
        }
    }
    // Accept the best sufficient-decrease point of the bracket, if any.
    if lo > 0.0 && f_lo < f0 {
        let _ = eval(lo, x_new, g_new);
        return LineSearch {
            accepted: Some((lo, f_lo)),
            evaluations: evaluations.get(),
        };
    }
    LineSearch {
        accepted: None,
        evaluations: evaluations.get(),
    }
}

#[cfg(test)]
mod tests;
