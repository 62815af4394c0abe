//! Cumulative distribution functions with the derivatives the constraint gradients need.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | Φ(x), φ(x) | [`normal_cdf`], [`normal_pdf`] | standard normal CDF and density |
//! | k | `shape` | Gamma shape (the paper's α in Γ(α, β)) |
//! | β | `rate` | Gamma rate (pdf = βᵏ xᵏ⁻¹ e^(−βx) / Γ(k)) |
//! | P(k, y) | [`regularized_lower_gamma`] | regularised lower incomplete gamma function |
//! | F(x; k, β) | [`gamma_cdf`] | Gamma CDF = P(k, βx) |
//!
//! The waypoint constraint (method.md §5) needs ∂F/∂k, which has no closed form. It is computed
//! by forward-mode differentiation of the two classical evaluations of P: the power series
//! P = yᵏ e^(−y) / Γ(k+1) · Σₙ yⁿ / ((k+1)…(k+n)) for y < k + 1, and the continued fraction of
//! Q = 1 − P (modified Lentz) for y ≥ k + 1. Both are differentiated term by term in k: the
//! series terms tₙ have ∂tₙ/∂k = −tₙ Σⱼ₌₁ⁿ 1/(k+j), and every quantity of the Lentz recurrence
//! carries its k-derivative alongside its value. Iteration stops when the next term changes
//! neither the value nor the derivative by more than [`GAMMA_SERIES_EPS`] relative, so the
//! result is as accurate as the value (tests: reference values at 20 digits, an independent
//! Gauss–Legendre quadrature of ∂P/∂k, and Richardson-extrapolated central differences).

use statrs::function::erf::erfc;
use statrs::function::gamma::{digamma, ln_gamma};

/// 1/√(2π).
const FRAC_1_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// Relative truncation tolerance of the gamma series and continued fraction.
pub const GAMMA_SERIES_EPS: f64 = 1e-16;

/// Iteration cap of the gamma series and continued fraction. Both need O(√k) terms when y ≈ k,
/// so this cap covers shapes up to about 10⁸; beyond it the last partial sum is returned.
pub const GAMMA_MAX_ITERATIONS: usize = 200_000;

/// Smallest magnitude the Lentz recurrence lets a denominator take.
const LENTZ_TINY: f64 = 1e-300;

/// Standard normal density φ(x).
pub fn normal_pdf(x: f64) -> f64 {
    FRAC_1_SQRT_2PI * (-0.5 * x * x).exp()
}

/// Standard normal CDF Φ(x), accurate in both tails (via erfc).
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

/// P(k, y) and its partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowerGamma {
    /// P(k, y).
    pub value: f64,
    /// ∂P/∂y = y^(k−1) e^(−y) / Γ(k).
    pub d_y: f64,
    /// ∂P/∂k.
    pub d_shape: f64,
}

/// Gamma CDF F(x; k, β) = P(k, βx) and its partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GammaCdf {
    /// F(x; k, β).
    pub value: f64,
    /// ∂F/∂x (the density).
    pub d_x: f64,
    /// ∂F/∂k.
    pub d_shape: f64,
    /// ∂F/∂β.
    pub d_rate: f64,
}

/// Regularised lower incomplete gamma function P(k, y) with ∂P/∂y and ∂P/∂k.
///
/// Defined for `shape > 0` and `y ≥ 0`; `y ≤ 0` gives P = 0 with zero derivatives (∂P/∂y at 0
/// is reported as its one-sided limit: +∞ for k < 1, 1 for k = 1, 0 for k > 1). A non-positive
/// or non-finite `shape`, or a NaN `y`, gives NaN in every field: callers check their inputs
/// (the waypoint constraint never passes such values). `y = +∞` gives P = 1.
pub fn regularized_lower_gamma(shape: f64, y: f64) -> LowerGamma {
    let k = shape;
    if !(k > 0.0 && k.is_finite()) || y.is_nan() {
        return LowerGamma {
            value: f64::NAN,
            d_y: f64::NAN,
            d_shape: f64::NAN,
        };
    }
    if y <= 0.0 {
        let d_y = if k < 1.0 {
            f64::INFINITY
        } else if k > 1.0 {
            0.0
        } else {
            1.0
        };
        return LowerGamma {
            value: 0.0,
            d_y,
            d_shape: 0.0,
        };
    }
    if y == f64::INFINITY {
        return LowerGamma {
            value: 1.0,
            d_y: 0.0,
            d_shape: 0.0,
        };
    }
    let ln_y = y.ln();
    let ln_pre = ln_gamma_prefactor(k, y, ln_y);
    let d_y = (ln_pre - ln_y).exp();
    let (value, d_shape) = if y < k + 1.0 {
        lower_series(k, y, ln_y, ln_pre)
    } else {
        let (q, dq) = upper_continued_fraction(k, y, ln_y, ln_pre);
        (1.0 - q, -dq)
    };
    LowerGamma {
        value: value.clamp(0.0, 1.0),
        d_y,
        d_shape,
    }
}

/// ln(yᵏ e^(−y) / Γ(k)), without the cancellation of k ln y against ln Γ(k) for large k.
///
/// For k ≥ 10 it uses Stirling's series ln Γ(k) = (k − ½) ln k − k + ½ ln 2π + δ(k), so that
/// k ln y − y − ln Γ(k) = k (ln(1+ε) − ε) + ½ ln k − ½ ln 2π − δ(k) with ε = (y − k)/k; the
/// direct form loses about log10(k ln k) digits (1e-10 relative at k = 10⁵).
fn ln_gamma_prefactor(k: f64, y: f64, ln_y: f64) -> f64 {
    if k < 10.0 {
        return k * ln_y - y - ln_gamma(k);
    }
    let eps = (y - k) / k;
    let inv = 1.0 / k;
    let inv2 = inv * inv;
    // δ(k) = 1/(12k) − 1/(360k³) + 1/(1260k⁵) − 1/(1680k⁷) + 1/(1188k⁹) − 691/(360360k¹¹)
    // + 1/(156k¹³): the first omitted term, 3617/(122400k¹⁵), is below 3e-17 for k ≥ 10.
    let stirling = inv
        * (1.0 / 12.0
            - inv2
                * (1.0 / 360.0
                    - inv2
                        * (1.0 / 1260.0
                            - inv2
                                * (1.0 / 1680.0
                                    - inv2
                                        * (1.0 / 1188.0
                                            - inv2 * (691.0 / 360_360.0 - inv2 / 156.0))))));
    k * (eps.ln_1p() - eps) + 0.5 * k.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln() - stirling
}

/// P(k, y) and ∂P/∂k by the power series (used for y < k + 1, where it converges fastest).
fn lower_series(k: f64, y: f64, ln_y: f64, ln_pre: f64) -> (f64, f64) {
    // P = pre · S, pre = yᵏ e^(−y) / Γ(k+1), S = Σ tₙ, t₀ = 1, tₙ = tₙ₋₁ · y / (k+n).
    let pre = (ln_pre - k.ln()).exp();
    if pre == 0.0 {
        return (0.0, 0.0);
    }
    let mut t = 1.0;
    let mut s = 1.0;
    // ds = ∂S/∂k = −Σ tₙ Hₙ with Hₙ = Σⱼ₌₁ⁿ 1/(k+j).
    let mut harmonic = 0.0;
    let mut ds = 0.0;
    for n in 1..=GAMMA_MAX_ITERATIONS {
        let kn = k + n as f64;
        t *= y / kn;
        harmonic += 1.0 / kn;
        s += t;
        ds -= t * harmonic;
        // For y < k + 1 the ratio y/(k+n+1) < 1 falls with n: the tail is below t·r/(1−r).
        let r = y / (kn + 1.0);
        let tail = t * r / (1.0 - r);
        if tail <= GAMMA_SERIES_EPS * s
            && tail * (harmonic + 1.0 / (1.0 - r)) <= GAMMA_SERIES_EPS * ds.abs()
        {
            break;
        }
    }
    let d_ln_pre = ln_y - digamma(k + 1.0);
    (pre * s, pre * (d_ln_pre * s + ds))
}

/// Q(k, y) = 1 − P(k, y) and ∂Q/∂k by the continued fraction (used for y ≥ k + 1).
fn upper_continued_fraction(k: f64, y: f64, ln_y: f64, ln_pre: f64) -> (f64, f64) {
    // Q = pre · h with pre = yᵏ e^(−y) / Γ(k) and h the continued fraction
    // 1/(y+1−k − 1(1−k)/(y+3−k − 2(2−k)/(y+5−k − …))), evaluated by the modified Lentz method
    // with every quantity paired with its k-derivative (suffix `_d`).
    let pre = ln_pre.exp();
    if pre == 0.0 {
        return (0.0, 0.0);
    }
    let mut b = y + 1.0 - k;
    let b_d = -1.0;
    let mut c = 1.0 / LENTZ_TINY;
    let mut c_d = 0.0;
    let mut d = 1.0 / b;
    let mut d_d = -b_d / (b * b);
    let mut h = d;
    let mut h_d = d_d;
    for i in 1..=GAMMA_MAX_ITERATIONS {
        let fi = i as f64;
        let an = -fi * (fi - k);
        let an_d = fi;
        b += 2.0;
        // d ← 1 / (an·d + b)
        let mut den = an * d + b;
        let den_d = an_d * d + an * d_d + b_d;
        if den.abs() < LENTZ_TINY {
            den = LENTZ_TINY;
        }
        d = 1.0 / den;
        d_d = -den_d * d * d;
        // c ← b + an / c
        let c_new = b + an / c;
        let c_new_d = b_d + an_d / c - an * c_d / (c * c);
        c = if c_new.abs() < LENTZ_TINY {
            LENTZ_TINY
        } else {
            c_new
        };
        c_d = c_new_d;
        let del = d * c;
        let del_d = d_d * c + d * c_d;
        h_d = h_d * del + h * del_d;
        h *= del;
        // Stop when the factor no longer changes h nor the log-derivative h_d/h.
        if (del - 1.0).abs() <= GAMMA_SERIES_EPS
            && (del_d / del).abs() <= GAMMA_SERIES_EPS * ((h_d / h).abs() + 1.0)
        {
            break;
        }
    }
    let d_ln_pre = ln_y - digamma(k);
    (pre * h, pre * (d_ln_pre * h + h_d))
}

/// Gamma (shape k, rate β) CDF at x: F = P(k, βx).
///
/// Same domain conventions as [`regularized_lower_gamma`]; `x ≤ 0` gives 0.
pub fn gamma_cdf(x: f64, shape: f64, rate: f64) -> f64 {
    regularized_lower_gamma(shape, rate * x).value
}

/// Gamma (shape k, rate β) CDF at x with ∂F/∂x, ∂F/∂k and ∂F/∂β.
///
/// ∂F/∂x = β ∂P/∂y and ∂F/∂β = x ∂P/∂y at y = βx; ∂F/∂k as in [`regularized_lower_gamma`].
/// Requires `rate > 0`; a non-positive or non-finite rate gives NaN in every field.
pub fn gamma_cdf_with_derivatives(x: f64, shape: f64, rate: f64) -> GammaCdf {
    if !(rate > 0.0 && rate.is_finite()) {
        return GammaCdf {
            value: f64::NAN,
            d_x: f64::NAN,
            d_shape: f64::NAN,
            d_rate: f64::NAN,
        };
    }
    let p = regularized_lower_gamma(shape, rate * x);
    let (d_x, d_rate) = if x > 0.0 {
        (rate * p.d_y, x * p.d_y)
    } else {
        (rate * p.d_y, 0.0)
    };
    GammaCdf {
        value: p.value,
        d_x,
        d_shape: p.d_shape,
        d_rate,
    }
}

/// ln Φ(x) and its derivative d ln Φ/dx = φ(x)/Φ(x), finite for every finite x (no underflow:
/// for x < −5 the Mills ratio Φ(x)/φ(x) comes from its continued fraction
/// 1/(−x + 1/(−x + 2/(−x + …))), so ln Φ = ln φ(x) + ln R and d ln Φ/dx = 1/R).
pub fn log_normal_cdf(x: f64) -> (f64, f64) {
    if x >= -8.0 {
        let p = normal_cdf(x);
        return (p.ln(), normal_pdf(x) / p);
    }
    // Lentz evaluation of R(x) = 1/(t + 1/(t + 2/(t + 3/(t + …)))), t = −x > 8.
    let t = -x;
    let mut f = t;
    let mut c = t;
    let mut d = 0.0;
    for n in 1..200 {
        let a = n as f64;
        d = t + a * d;
        d = if d.abs() < LENTZ_TINY { LENTZ_TINY } else { d };
        c = t + a / c;
        c = if c.abs() < LENTZ_TINY { LENTZ_TINY } else { c };
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    let r = 1.0 / f;
    let ln_phi = -0.5 * x * x - 0.5 * (2.0 * std::f64::consts::PI).ln();
    (ln_phi + r.ln(), 1.0 / r)
}

/// ln P(k, y) with ∂ln P/∂k and ∂ln P/∂y, finite where P underflows (y far below k): there the
/// power series P = yᵏ e^(−y)/Γ(k+1) · S, S = Σₙ yⁿ/((k+1)…(k+n)), is summed with its
/// derivatives and its prefactor kept as a logarithm. Above y = k + 1 (where P ≥ ½ roughly and
/// cannot underflow) it is ln of [`regularized_lower_gamma`]. Returned as
/// (ln P, ∂ln P/∂k, ∂ln P/∂y); `y ≤ 0` gives (−∞, 0, 0).
pub fn log_regularized_lower_gamma(shape: f64, y: f64) -> (f64, f64, f64) {
    let k = shape;
    if y <= 0.0 || k.is_nan() || k <= 0.0 {
        return (f64::NEG_INFINITY, 0.0, 0.0);
    }
    if y >= k + 1.0 {
        let p = regularized_lower_gamma(k, y);
        return (p.value.ln(), p.d_shape / p.value, p.d_y / p.value);
    }
    // Terms t_n = yⁿ/((k+1)…(k+n)): ∂t_n/∂k = −t_n Σ_{j≤n} 1/(k+j), ∂t_n/∂y = n t_n / y.
    let (mut term, mut harmonic) = (1.0, 0.0);
    let (mut sum, mut sum_k, mut sum_y) = (1.0, 0.0, 0.0);
    for n in 1..GAMMA_MAX_ITERATIONS {
        let a = k + n as f64;
        term *= y / a;
        harmonic += 1.0 / a;
        let d_term_k = -term * harmonic;
        sum += term;
        sum_k += d_term_k;
        sum_y += n as f64 * term / y;
        if term < GAMMA_SERIES_EPS * sum && d_term_k.abs() <= GAMMA_SERIES_EPS * sum_k.abs() {
            break;
        }
    }
    let ln_p = k * y.ln() - y - ln_gamma(k + 1.0) + sum.ln();
    let d_k = y.ln() - digamma(k + 1.0) + sum_k / sum;
    let d_y = k / y - 1.0 + sum_y / sum;
    (ln_p, d_k, d_y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use statrs::function::gamma::gamma_lr;

    #[test]
    fn values_agree_with_statrs_on_both_branches() {
        for &(k, y) in &[
            (0.3, 0.1),
            (2.0, 1.0),
            (2.0, 5.0),
            (50.0, 45.0),
            (50.0, 60.0),
            (200.0, 190.0),
            (200.0, 215.0),
        ] {
            // statrs itself drifts by ~1e-12 at k ≈ 10⁴ (large shapes are checked against mpmath
            // in tests/cdf_reference.rs), so this cross-check stays at moderate shapes.
            let p = regularized_lower_gamma(k, y).value;
            let r = gamma_lr(k, y);
            assert!((p - r).abs() <= 1e-12, "P({k}, {y}) = {p}, statrs {r}");
        }
    }

    #[test]
    fn edge_inputs_never_nan_for_valid_shapes() {
        let p = regularized_lower_gamma(2.0, 0.0);
        assert_eq!((p.value, p.d_shape), (0.0, 0.0));
        let p = regularized_lower_gamma(2.0, f64::INFINITY);
        assert!((p.value - 1.0).abs() < f64::EPSILON);
        let p = regularized_lower_gamma(3.0, 1e6);
        assert!(p.value.is_finite() && p.d_shape.is_finite() && p.d_y.is_finite());
        assert!(regularized_lower_gamma(-1.0, 1.0).value.is_nan());
    }
}
