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

pub use argmin_adapter::minimize_argmin;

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

/// The curvature pairs (s, y, 1/sᵀy) of L-BFGS, kept between calls so that a sequence of
/// closely related problems (Algorithm 1's rounds, whose multipliers change by a few per cent)
/// starts with a good inverse-Hessian model instead of a steepest-descent step.
///
/// The memory may also hold a diagonal initial inverse Hessian D ([`LbfgsMemory::preconditioned`]):
/// the two-loop recursion then starts from H⁰ = γ·D (γ = sᵀy / yᵀDy of the newest pair, 1 without
/// pairs) instead of γ·I, a steepest-descent restart goes along −D∇f, and the gradient test of
/// [`LbfgsOptions::grad_tol`] measures ‖D^½ ∇f‖∞, the gradient in the coordinates where H⁰ = I.
#[derive(Debug, Clone, Default)]
pub struct LbfgsMemory {
    pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    inv_diag: Option<Vec<f64>>,
}

impl LbfgsMemory {
    /// An empty memory whose initial inverse Hessian is `diag(inv_diag)` (entries > 0), e.g. the
    /// inverse of the known part of the Hessian.
    pub fn preconditioned(inv_diag: Vec<f64>) -> Self {
        Self {
            pairs: VecDeque::new(),
            inv_diag: Some(inv_diag),
        }
    }

    /// Number of curvature pairs held.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// True when no curvature pair is held.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The diagonal initial inverse Hessian, when set.
    pub fn inverse_diagonal(&self) -> Option<&[f64]> {
        self.inv_diag.as_deref()
    }

    /// out = H v, with H the current inverse-Hessian model (two-loop recursion over the pairs,
    /// from H⁰ = γ·D). Without pairs and without D, H = I.
    ///
    /// # Panics
    /// When `v` and `out` differ in length from the stored pairs or D.
    pub fn apply_inverse(&self, v: &[f64], out: &mut [f64]) {
        let mut scratch = vec![0.0; self.pairs.len().max(1)];
        out.copy_from_slice(v);
        two_loop(
            &self.pairs,
            self.inv_diag.as_deref(),
            out,
            &mut scratch,
            1.0,
        );
    }
}

/// d ← H d by the two-loop recursion (Nocedal & Wright Alg. 7.4), H⁰ = γ·D; `gamma_empty` is γ
/// when no pair is held.
fn two_loop(
    pairs: &VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    inv_diag: Option<&[f64]>,
    d: &mut [f64],
    alpha_buf: &mut [f64],
    gamma_empty: f64,
) {
    for (i, (s, y, rho)) in pairs.iter().enumerate().rev() {
        let a = rho * dot(s, d);
        alpha_buf[i] = a;
        d.iter_mut().zip(y).for_each(|(di, yi)| *di -= a * yi);
    }
    let gamma = pairs
        .back()
        .map_or(gamma_empty, |(s, y, _)| match inv_diag {
            Some(h) => dot(s, y) / y.iter().zip(h).map(|(yi, hi)| yi * yi * hi).sum::<f64>(),
            None => dot(s, y) / dot(y, y),
        });
    match inv_diag {
        Some(h) => d.iter_mut().zip(h).for_each(|(di, hi)| *di *= gamma * hi),
        None => d.iter_mut().for_each(|di| *di *= gamma),
    }
    for (i, (s, y, rho)) in pairs.iter().enumerate() {
        let b = rho * dot(y, d);
        let a = alpha_buf[i];
        d.iter_mut().zip(s).for_each(|(di, si)| *di += (a - b) * si);
    }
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
    let budget = max_line_search_evaluations.max(1);
    let n = f.dim();
    let mut x = x0.to_vec();
    let mut g = vec![0.0; n];
    let mut fx = f.value_and_gradient(&x, &mut g);
    let mut evaluations = 1;
    let pairs = &mut memory.pairs;
    if pairs.front().is_some_and(|(s, _, _)| s.len() != n) {
        pairs.clear();
    }
    if memory.inv_diag.as_ref().is_some_and(|h| h.len() != n) {
        memory.inv_diag = None;
    }
    let inv_diag = memory.inv_diag.as_deref();
    let mut d = vec![0.0; n];
    let mut alpha_buf = vec![0.0; opts.memory.max(pairs.len()).max(1)];
    let mut x_new = vec![0.0; n];
    let mut g_new = vec![0.0; n];
    if !fx.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return LbfgsResult {
            x,
            value: fx,
            iterations: 0,
            evaluations,
            status: LbfgsStatus::LineSearchFailed,
        };
    }
    for iter in 0..opts.max_iters {
        if scaled_inf_norm(&g, inv_diag) <= opts.grad_tol * fx.abs().max(1.0) {
            return LbfgsResult {
                x,
                value: fx,
                iterations: iter,
                evaluations,
                status: LbfgsStatus::Converged,
            };
        }
        // Two-loop recursion: d = −H g.
        // Without D the first step is scaled to unit length (‖d‖∞ ≤ 1); with D it is the
        // Newton step of the D⁻¹ model.
        let gamma_empty = if inv_diag.is_some() {
            1.0
        } else {
            1.0 / inf_norm(&g).max(1.0)
        };
        d.copy_from_slice(&g);
        two_loop(pairs, inv_diag, &mut d, &mut alpha_buf, gamma_empty);
        d.iter_mut().for_each(|di| *di = -*di);
        let mut slope = dot(&g, &d);
        if slope >= 0.0 || slope.is_nan() {
            // Lost curvature information: restart along the (scaled) steepest descent.
            pairs.clear();
            d.copy_from_slice(&g);
            two_loop(pairs, inv_diag, &mut d, &mut alpha_buf, gamma_empty);
            d.iter_mut().for_each(|di| *di = -*di);
            slope = dot(&g, &d);
        }
        let ls = line_search(f, &x, fx, &d, slope, budget, &mut x_new, &mut g_new);
        evaluations += ls.evaluations;
        let Some((step, f_new)) = ls.accepted else {
            return LbfgsResult {
                x,
                value: fx,
                iterations: iter,
                evaluations,
                status: LbfgsStatus::LineSearchFailed,
            };
        };
        let s: Vec<f64> = d.iter().map(|di| step * di).collect();
        let y: Vec<f64> = g_new.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &y);
        if sy > 1e-16 * dot(&y, &y).sqrt() * dot(&s, &s).sqrt() && sy > 0.0 {
            while pairs.len() >= opts.memory.max(1) {
                pairs.pop_front();
            }
            pairs.push_back((s, y, 1.0 / sy));
        }
        let decrease = fx - f_new;
        x.copy_from_slice(&x_new);
        g.copy_from_slice(&g_new);
        let f_old = fx;
        fx = f_new;
        if decrease.abs() <= opts.cost_tol * f_old.abs().max(1.0) {
            return LbfgsResult {
                x,
                value: fx,
                iterations: iter + 1,
                evaluations,
                status: LbfgsStatus::Converged,
            };
        }
    }
    LbfgsResult {
        x,
        value: fx,
        iterations: opts.max_iters,
        evaluations,
        status: LbfgsStatus::MaxIters,
    }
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
mod tests {
    use super::*;

    /// Rosenbrock in n dimensions.
    struct Rosenbrock(usize);

    impl Objective for Rosenbrock {
        fn dim(&self) -> usize {
            self.0
        }
        fn value_and_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
            g.iter_mut().for_each(|v| *v = 0.0);
            let mut f = 0.0;
            for i in 0..self.0 - 1 {
                let a = x[i + 1] - x[i] * x[i];
                let b = 1.0 - x[i];
                f += 100.0 * a * a + b * b;
                g[i] += -400.0 * a * x[i] - 2.0 * b;
                g[i + 1] += 200.0 * a;
            }
            f
        }
    }

    #[test]
    fn own_lbfgs_finds_the_rosenbrock_minimum() {
        let r = minimize(
            &Rosenbrock(6),
            &[-1.2, 1.0, -1.2, 1.0, -1.2, 1.0],
            &LbfgsOptions::default(),
        );
        assert_eq!(r.status, LbfgsStatus::Converged, "{r:?}");
        assert!(r.x.iter().all(|v| (v - 1.0).abs() < 1e-5), "{r:?}");
    }

    #[test]
    fn argmin_lbfgs_finds_the_rosenbrock_minimum() {
        let r = minimize_argmin(
            &Rosenbrock(6),
            &[-1.2, 1.0, -1.2, 1.0, -1.2, 1.0],
            &LbfgsOptions::default(),
        );
        assert!(r.x.iter().all(|v| (v - 1.0).abs() < 1e-4), "{r:?}");
    }

    /// |x₀| + 0.01 x₁²: a kink at x₀ = 0.
    struct Kink;

    impl Objective for Kink {
        fn dim(&self) -> usize {
            2
        }
        fn value_and_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
            g[0] = x[0].signum();
            g[1] = 0.02 * x[1];
            x[0].abs() + 0.01 * x[1] * x[1]
        }
    }

    #[test]
    fn a_line_search_budget_bounds_the_zoom_into_a_kink() {
        let opts = LbfgsOptions {
            max_iters: 30,
            ..LbfgsOptions::default()
        };
        let x0 = [0.3, 1.0];
        let f0 = Kink.value_and_gradient(&x0, &mut [0.0; 2]);
        let run = |budget: usize| {
            minimize_warm_with(&Kink, &x0, &opts, &mut LbfgsMemory::default(), budget)
        };
        let full = run(LINE_SEARCH_EVALUATIONS);
        let capped = run(8);
        // Each line search of the capped run (the iterations and a last, failed one) takes at
        // most 8 evaluations plus the fallback's one.
        assert!(
            capped.evaluations <= 1 + 9 * (capped.iterations + 1),
            "{capped:?}"
        );
        // The strong-Wolfe zoom into the kink costs the full budget far more.
        assert!(
            full.evaluations > 2 * capped.evaluations,
            "{full:?} vs {capped:?}"
        );
        // Both descend.
        assert!(full.value < f0 && capped.value < f0, "{full:?} {capped:?}");
    }

    #[test]
    fn a_nonfinite_start_stops_at_once() {
        struct Bad;
        impl Objective for Bad {
            fn dim(&self) -> usize {
                1
            }
            fn value_and_gradient(&self, _x: &[f64], g: &mut [f64]) -> f64 {
                g[0] = f64::NAN;
                f64::NAN
            }
        }
        let r = minimize(&Bad, &[0.0], &LbfgsOptions::default());
        assert_eq!(r.status, LbfgsStatus::LineSearchFailed);
        assert_eq!(r.iterations, 0);
    }
}
