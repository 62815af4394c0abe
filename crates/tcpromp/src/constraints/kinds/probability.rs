//! The probabilities of the constraints from their moment-matched E and V (normal and Gamma
//! forms, direct and log), and the joint range's exact Gaussian probability.

use super::*;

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
