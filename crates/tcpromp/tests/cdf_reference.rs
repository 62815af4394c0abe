//! Normal and Gamma CDFs against independent references: mpmath values at 50 digits
//! (`tests/data/cdf_reference_values.csv`, copied from `../shared/reference/`), an independent
//! Gauss–Legendre quadrature of ∂P/∂k, and Richardson-extrapolated central differences.

mod common;

use proptest::prelude::*;
use statrs::function::gamma::{digamma, gamma_lr, ln_gamma};
use tcpromp::constraints::cdf::{
    gamma_cdf, gamma_cdf_with_derivatives, normal_cdf, normal_pdf, regularized_lower_gamma,
};
use tcpromp::constraints::prec;

/// One row of the reference CSV.
struct Row {
    dist: String,
    p1: f64,
    p2: f64,
    x: f64,
    cdf: f64,
    sf: f64,
    pdf: f64,
}

fn reference_rows() -> Vec<Row> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/cdf_reference_values.csv"
    );
    let text = std::fs::read_to_string(path).expect("tests/data/cdf_reference_values.csv");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("dist"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            Row {
                dist: f[0].to_string(),
                p1: num(1),
                p2: num(2),
                x: num(3),
                cdf: num(4),
                sf: num(5),
                pdf: num(6),
            }
        })
        .collect()
}

/// |a − b| ≤ tol · max(|b|, tiny): relative with an absolute floor for values near zero.
fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-300)
}

#[test]
fn normal_matches_reference_values() {
    let rows: Vec<Row> = reference_rows()
        .into_iter()
        .filter(|r| r.dist == "normal")
        .collect();
    assert!(rows.len() >= 20);
    for r in rows {
        let z = (r.x - r.p1) / r.p2;
        let cdf = normal_cdf(z);
        let sf = normal_cdf(-z);
        let pdf = normal_pdf(z) / r.p2;
        assert!(
            close(cdf, r.cdf, prec::CDF_REFERENCE_REL),
            "Φ({z}) = {cdf}, ref {}",
            r.cdf
        );
        assert!(
            close(sf, r.sf, prec::CDF_REFERENCE_REL),
            "1−Φ({z}) = {sf}, ref {}",
            r.sf
        );
        assert!(
            close(pdf, r.pdf, prec::CDF_REFERENCE_REL),
            "φ({z}) = {pdf}, ref {}",
            r.pdf
        );
    }
}

#[test]
fn gamma_matches_reference_values() {
    let rows: Vec<Row> = reference_rows()
        .into_iter()
        .filter(|r| r.dist == "gamma_shape_rate")
        .collect();
    assert!(rows.len() >= 10);
    for r in rows {
        let g = gamma_cdf_with_derivatives(r.x, r.p1, r.p2);
        assert!(
            close(g.value, r.cdf, prec::CDF_REFERENCE_REL),
            "F({}; {}, {}) = {}, ref {}",
            r.x,
            r.p1,
            r.p2,
            g.value,
            r.cdf
        );
        // The complement is only as accurate as 1 − F in absolute terms.
        assert!(
            (1.0 - g.value - r.sf).abs() <= prec::CDF_REFERENCE_ABS,
            "sf at x={}, k={}, β={}: {} vs {}",
            r.x,
            r.p1,
            r.p2,
            1.0 - g.value,
            r.sf
        );
        assert!(
            close(g.d_x, r.pdf, prec::CDF_REFERENCE_REL),
            "pdf({}; {}, {}) = {}, ref {}",
            r.x,
            r.p1,
            r.p2,
            g.d_x,
            r.pdf
        );
    }
}

/// Independent oracle for ∂P/∂k = ∫₀^y (ln t − ψ(k)) t^(k−1) e^(−t) / Γ(k) dt, integrated in
/// s = ln t (a smooth bell, no singularity at t = 0) by composite 20-point Gauss–Legendre.
fn d_shape_quadrature(k: f64, y: f64) -> f64 {
    let (nodes, weights) = gauss_legendre_20();
    let psi = digamma(k);
    let lg = ln_gamma(k);
    let s_hi = y.ln();
    // Below s_lo the integrand is below e^(−50) of its peak (it decays like e^(k s)).
    let s_lo = y.min(k).ln() - 50.0 / k - 10.0;
    let panels = 4000;
    let width = (s_hi - s_lo) / panels as f64;
    let mut sum = 0.0;
    for p in 0..panels {
        let a = s_lo + p as f64 * width;
        for (x, w) in nodes.iter().zip(weights.iter()) {
            let s = a + 0.5 * width * (1.0 + x);
            let t = s.exp();
            sum += 0.5 * width * w * (s - psi) * (k * s - t - lg).exp();
        }
    }
    sum
}

/// Nodes and weights of 20-point Gauss–Legendre on [−1, 1], by Newton on P₂₀.
fn gauss_legendre_20() -> (Vec<f64>, Vec<f64>) {
    let n = 20;
    let mut nodes = Vec::new();
    let mut weights = Vec::new();
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for j in 2..=n {
                let p2 = ((2 * j - 1) as f64 * x * p1 - (j - 1) as f64 * p0) / j as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        nodes.push(x);
        weights.push(2.0 / ((1.0 - x * x) * dp * dp));
    }
    (nodes, weights)
}

/// ∂P/∂k by Richardson-extrapolated central differences of statrs' P (an independent value).
fn d_shape_richardson(k: f64, y: f64) -> f64 {
    let d = |h: f64| (gamma_lr(k + h, y) - gamma_lr(k - h, y)) / (2.0 * h);
    // P varies in k on the scale √k (k ≥ 1) or k (k < 1).
    let h = 1e-3 * k.sqrt().min(k).max(1e-3);
    (4.0 * d(h / 2.0) - d(h)) / 3.0
}

#[test]
fn shape_derivative_matches_mpmath_reference() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/gamma_shape_derivative_reference.csv"
    );
    let text =
        std::fs::read_to_string(path).expect("tests/data/gamma_shape_derivative_reference.csv");
    let mut n = 0;
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("shape"))
    {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        let (k, y, p_ref, d_ref) = (f[0], f[1], f[2], f[3]);
        let p = regularized_lower_gamma(k, y);
        assert!(
            close(p.value, p_ref, prec::CDF_REFERENCE_REL),
            "P({k}, {y}) = {}, ref {p_ref}",
            p.value
        );
        assert!(
            (p.d_shape - d_ref).abs()
                <= prec::GAMMA_SHAPE_DERIVATIVE_ABS
                    + prec::GAMMA_SHAPE_DERIVATIVE_REL * d_ref.abs(),
            "∂P/∂k at k={k}, y={y}: {} vs mpmath {d_ref}",
            p.d_shape
        );
        n += 1;
    }
    assert!(n >= 15, "only {n} reference rows");
}

#[test]
fn shape_derivative_matches_quadrature_oracle() {
    for &(k, y) in &[
        (0.1, 1e-5),
        (0.5, 0.5),
        (1.0, 1.0),
        (2.0, 1.0),
        (2.0, 7.0),
        (3.0, 2.5),
        (10.0, 5.0),
        (10.0, 14.0),
        (50.0, 60.0),
        (100.0, 100.0),
        (400.0, 380.0),
    ] {
        let fast = regularized_lower_gamma(k, y).d_shape;
        let oracle = d_shape_quadrature(k, y);
        assert!(
            (fast - oracle).abs()
                <= prec::GAMMA_SHAPE_DERIVATIVE_ABS
                    + prec::GAMMA_SHAPE_DERIVATIVE_REL * oracle.abs(),
            "∂P/∂k at k={k}, y={y}: {fast} vs quadrature {oracle}"
        );
    }
}

#[test]
fn shape_derivative_of_large_shapes_matches_differences() {
    for &(k, y) in &[(1e4, 1e4 - 80.0), (1e4, 1e4 + 120.0), (1e5, 1e5 + 200.0)] {
        let fast = regularized_lower_gamma(k, y).d_shape;
        let fd = d_shape_richardson(k, y);
        assert!(
            (fast - fd).abs() <= prec::GAMMA_FD_ABS + prec::GAMMA_FD_REL * fd.abs(),
            "∂P/∂k at k={k}, y={y}: {fast} vs differences {fd}"
        );
    }
}

proptest! {
    #![proptest_config(common::proptest_config(64))]

    /// All three partial derivatives of F(x; k, β) against central differences.
    #[test]
    fn gamma_cdf_derivatives_match_central_differences(
        ln_k in -2.0f64..5.0, ln_rate in -3.0f64..3.0, ratio in 0.05f64..3.0
    ) {
        let k = ln_k.exp();
        let rate = ln_rate.exp();
        let x = ratio * k / rate; // around the mean k/β
        let g = gamma_cdf_with_derivatives(x, k, rate);
        let rel_step = 1e-5;
        let (hx, hr) = (rel_step * x, rel_step * rate);
        let fd_x = (gamma_lr(k, rate * (x + hx)) - gamma_lr(k, rate * (x - hx))) / (2.0 * hx);
        let fd_k = d_shape_richardson(k, rate * x);
        let fd_r = (gamma_lr(k, (rate + hr) * x) - gamma_lr(k, (rate - hr) * x)) / (2.0 * hr);
        for (name, a, b) in [("x", g.d_x, fd_x), ("shape", g.d_shape, fd_k), ("rate", g.d_rate, fd_r)] {
            prop_assert!(
                (a - b).abs() <= prec::GAMMA_FD_ABS + prec::GAMMA_FD_REL * b.abs(),
                "∂F/∂{} at x={}, k={}, β={}: {} vs {}", name, x, k, rate, a, b
            );
        }
        prop_assert!(g.value >= 0.0 && g.value <= 1.0);
    }

    /// The CDFs are monotone in x.
    #[test]
    fn cdfs_are_monotone(ln_k in -2.0f64..4.0, x in 0.0f64..50.0, dx in 1e-3f64..5.0, z in -9.0f64..9.0) {
        let k = ln_k.exp();
        prop_assert!(gamma_cdf(x + dx, k, 1.0) >= gamma_cdf(x, k, 1.0));
        prop_assert!(normal_cdf(z + dx) >= normal_cdf(z));
    }
}
