//! Tests of the task-space constraint sets: gradients against central differences, the
//! probability forms against statrs and closed forms, degenerate and underflowing cases.

use super::*;

#[path = "../../../../tests/optimize_support/task_set.rs"]
mod task_set;

fn set() -> TaskSpaceSet {
    task_set::one_of_each(
        ([0.3, -0.2], 0.4),
        ([0.6, 0.8], 0.5),
        ([0.1, 0.2], 0.5),
        Some((1, 0.1, 0.6)),
    )
}

#[test]
fn gradients_match_central_differences() {
    for moments in [TaskMoments::Corners, TaskMoments::AxisPoints] {
        check_gradients(&set().with_moment_set(moments));
    }
}

#[test]
fn sigma_points_see_a_mean_inside_an_obstacle_that_corners_miss() {
    let one = |m: TaskMoments| {
        let s = TaskSpaceSet::new(
            2,
            vec![TaskConstraint::Repeller {
                center: vec![0.0, 0.0],
                radius: 0.5,
            }],
            vec!["r".into()],
        )
        .with_moment_set(m);
        let mut e = Evaluation::default();
        s.evaluate(&[0.05, 0.0], &[0.5, 0.5], false, &mut e);
        e.probabilities[0]
    };
    assert!(one(TaskMoments::Corners) > 0.99);
    assert!(one(TaskMoments::AxisPoints) < 0.9);
}

fn check_gradients(s: &TaskSpaceSet) {
    let mu = [0.2, 0.35];
    let ls = [(0.15f64).ln(), (0.1f64).ln()];
    let sig = |l: &[f64; 2]| [l[0].exp(), l[1].exp()];
    let mut e = Evaluation::default();
    s.evaluate(&mu, &sig(&ls), true, &mut e);
    let h = 1e-6;
    let mut ep = Evaluation::default();
    let mut em = Evaluation::default();
    for k in 0..2 {
        let (mut mp, mut mm) = (mu, mu);
        mp[k] += h;
        mm[k] -= h;
        s.evaluate(&mp, &sig(&ls), false, &mut ep);
        s.evaluate(&mm, &sig(&ls), false, &mut em);
        for j in 0..4 {
            let fd = (ep.probabilities[j] - em.probabilities[j]) / (2.0 * h);
            let g = e.grad_mu[j * 2 + k];
            assert!(
                (fd - g).abs() < 1e-5 * (1.0 + g.abs()),
                "mu c{j} k{k}: {g} vs {fd}"
            );
        }
        let (mut lp, mut lm) = (ls, ls);
        lp[k] += h;
        lm[k] -= h;
        s.evaluate(&mu, &sig(&lp), false, &mut ep);
        s.evaluate(&mu, &sig(&lm), false, &mut em);
        for j in 0..4 {
            let fd = (ep.probabilities[j] - em.probabilities[j]) / (2.0 * h);
            let g = e.grad_log_sigma[j * 2 + k];
            assert!(
                (fd - g).abs() < 1e-5 * (1.0 + g.abs()),
                "ls c{j} k{k}: {g} vs {fd}"
            );
        }
    }
}

/// Where the first series term underflows (x ≈ 37–40 σ from a) the value is still exact: 1
/// above the mean, 0 below (statrs' `gamma_lr` as the oracle); the two cases of a Table 4
/// trace where a series-only version ran 200 000 terms.
#[test]
fn gamma_p_is_exact_where_the_first_series_term_underflows() {
    use statrs::function::gamma::gamma_lr;
    for a in [53.2, 613.7, 5710.6, 9108.4, 4e4] {
        for sd in [-39.0, -37.5, 37.5, 39.0] {
            let x: f64 = a + sd * f64::sqrt(a);
            if x <= 0.0 {
                continue;
            }
            let (p, da, _) = gamma_p_with_derivatives(a, x);
            let exact = gamma_lr(a, x);
            assert!((p - exact).abs() < 1e-15, "a {a} x {x}: {p} vs {exact}");
            assert!(da.abs() < 1e-12, "a {a} x {x}: dP/da {da}");
            assert!((p - if sd > 0.0 { 1.0 } else { 0.0 }).abs() < 1e-15);
        }
    }
    for (a, x) in [
        (9108.403955217193, 5260.303775118747),
        (613.6715591959974, 80.62813974351441),
    ] {
        let (p, da, _) = gamma_p_with_derivatives(a, x);
        assert!(
            p.abs() < 1e-300 && da.abs() < 1e-300,
            "a {a} x {x}: {p} {da}"
        );
    }
}

#[test]
fn gamma_series_matches_statrs_and_its_shape_derivative_central_differences() {
    for &(a, x) in &[
        (0.5, 0.2),
        (2.0, 1.5),
        (10.0, 14.0),
        (300.0, 280.0),
        (1e4, 1.02e4),
    ] {
        let (p, da, dx) = gamma_p_with_derivatives(a, x);
        let reference = statrs::function::gamma::gamma_lr(a, x);
        assert!(
            (p - reference).abs() < 1e-12,
            "P({a},{x}) {p} vs {reference}"
        );
        let h = 1e-6 * a;
        let fd_a = (gamma_p_with_derivatives(a + h, x).0 - gamma_p_with_derivatives(a - h, x).0)
            / (2.0 * h);
        let hx = 1e-6 * x;
        let fd_x = (gamma_p_with_derivatives(a, x + hx).0 - gamma_p_with_derivatives(a, x - hx).0)
            / (2.0 * hx);
        assert!(
            (da - fd_a).abs() < 1e-6 * (1.0 + da.abs()),
            "dP/da {da} vs {fd_a}"
        );
        assert!(
            (dx - fd_x).abs() < 1e-6 * (1.0 + dx.abs()),
            "dP/dx {dx} vs {fd_x}"
        );
    }
}

#[test]
fn a_wall_matches_the_closed_form_of_the_corner_set() {
    #![allow(clippy::needless_range_loop)]
    // Corner set of a linear map: E = nᵀμ − b, V = 4 Σ n_k² σ_k².
    let s = set();
    let mut e = Evaluation::default();
    s.evaluate(&[0.2, 0.35], &[0.15, 0.1], false, &mut e);
    let mean = 0.6 * 0.2 + 0.8 * 0.35 - 0.5;
    let sd = (4.0 * (0.36 * 0.0225 + 0.64 * 0.01f64)).sqrt();
    assert!((e.probabilities[1] - normal_cdf(-mean / sd)).abs() < 1e-14);
}

#[test]
fn degenerate_variance_gives_zero_or_one_not_nan() {
    let s = TaskSpaceSet::new(
        2,
        vec![TaskConstraint::Repeller {
            center: vec![0.0, 0.0],
            radius: 0.5,
        }],
        vec!["r".into()],
    );
    let mut e = Evaluation::default();
    // μ at the centre: every corner is at the same distance 2√2 σ.
    s.evaluate(&[0.0, 0.0], &[0.1, 0.1], true, &mut e);
    assert!((e.probabilities[0]).abs() < 1e-15);
    s.evaluate(&[0.0, 0.0], &[1.0, 1.0], true, &mut e);
    assert!((e.probabilities[0] - 1.0).abs() < 1e-15);
    assert!(e.grad_mu.iter().all(|g| g.is_finite()));
}

/// ln Φ and its derivative against ln(Φ) where Φ is representable, and against central
/// differences of ln Φ itself down to x = −200 (Φ ≈ 10⁻⁸⁶⁸⁹, far below f64).
#[test]
fn log_normal_cdf_matches_ln_phi_and_its_central_differences() {
    use crate::constraints::cdf::log_normal_cdf;
    for x in [-8.0, -5.5, -1.0, 0.0, 2.0] {
        let (lp, d) = log_normal_cdf(x);
        let reference = normal_cdf(x).ln();
        assert!(
            (lp - reference).abs() <= 1e-14 * reference.abs().max(1.0),
            "{x}: {lp} vs {reference}"
        );
        let reference_d = normal_pdf(x) / normal_cdf(x);
        assert!(
            (d - reference_d).abs() <= 1e-14 * reference_d.max(1.0),
            "{x}: {d} vs {reference_d}"
        );
    }
    // Beyond −8, the continued fraction against ln(erfc(−x/√2)/2) of Python's math.erfc
    // (statrs' erfc is 1e-12 off there: −39.1973964281651 at −8.5).
    for (x, reference) in [
        (-8.5, -39.197396428217665),
        (-11.4, -68.34010387363433),
        (-20.0, -203.91715537109724),
        (-37.0, -689.0305855768905),
    ] {
        let (lp, _) = log_normal_cdf(x);
        assert!(
            (lp - reference).abs() <= 1e-14 * reference.abs(),
            "{x}: {lp} vs {reference}"
        );
    }
    for x in [-200.0, -60.0, -39.0, -11.4, -6.0] {
        let (lp, d) = log_normal_cdf(x);
        assert!(lp.is_finite() && d.is_finite() && d > 0.0);
        let h = 1e-5;
        let fd = (log_normal_cdf(x + h).0 - log_normal_cdf(x - h).0) / (2.0 * h);
        assert!((fd - d).abs() <= 1e-6 * d, "{x}: {d} vs {fd}");
    }
}

/// ln P(k, y) against ln of statrs' P where representable, and its derivatives against
/// central differences, also where P ≈ 10⁻³⁰ and where P underflows (k = 2000, y = 100).
#[test]
fn log_lower_gamma_matches_statrs_and_central_differences() {
    use crate::constraints::cdf::log_regularized_lower_gamma as lg;
    use statrs::function::gamma::gamma_lr;
    for (k, y) in [
        (2.0, 1.5),
        (50.0, 20.0),
        (613.7, 400.0),
        (300.0, 280.0),
        (10.0, 14.0),
    ] {
        let (lp, _, _) = lg(k, y);
        let reference = gamma_lr(k, y).ln();
        assert!(
            (lp - reference).abs() <= 1e-10 * reference.abs().max(1.0),
            "{k} {y}: {lp} vs {reference}"
        );
    }
    // P(70, 12) ≈ 1e-30; P(2000, 100) ≈ 1e-3600.
    let (lp30, _, _) = lg(70.0, 12.0);
    assert!(
        (lp30 / std::f64::consts::LN_10 + 30.0).abs() < 5.0,
        "{lp30}"
    );
    for (k, y) in [(70.0, 12.0), (2000.0, 100.0), (5.0, 3.0)] {
        let (lp, dk, dy) = lg(k, y);
        assert!(lp.is_finite());
        let (hk, hy) = (1e-6 * k, 1e-6 * y);
        let fdk = (lg(k + hk, y).0 - lg(k - hk, y).0) / (2.0 * hk);
        let fdy = (lg(k, y + hy).0 - lg(k, y - hy).0) / (2.0 * hy);
        assert!(
            (fdk - dk).abs() <= 1e-5 * dk.abs().max(1.0),
            "{k} {y}: d/dk {dk} vs {fdk}"
        );
        assert!(
            (fdy - dy).abs() <= 1e-5 * dy.abs().max(1.0),
            "{k} {y}: d/dy {dy} vs {fdy}"
        );
    }
}

/// The set's log-form gradient rows against central differences of its ln F, at a wall with
/// F ≈ 10⁻³⁰, a repeller (tangent) with F ≈ 10⁻³⁰ and a waypoint with F ≈ 10⁻³⁰, for
/// both point sets.
#[test]
fn log_form_gradients_match_central_differences_at_f_1e_minus_30() {
    let wall = TaskConstraint::Wall {
        normal: vec![0.6, 0.8],
        offset: 0.5,
    };
    let rep = TaskConstraint::Repeller {
        center: vec![0.0, 0.0],
        radius: 1.0,
    };
    let way = TaskConstraint::Waypoint {
        point: vec![0.0, 0.0],
        tolerance: 0.3,
    };
    let cases: Vec<(TaskConstraint, [f64; 2], [f64; 2], TaskMoments)> = vec![
        // nᵀμ − b = 1.14·… chosen so that z ≈ −11.4 (exact moments: sd = 0.1).
        (
            wall.clone(),
            [0.6 * 1.64, 0.8 * 1.64],
            [0.1, 0.1],
            TaskMoments::Tangent,
        ),
        (
            wall,
            [0.6 * 2.78, 0.8 * 2.78],
            [0.1, 0.1],
            TaskMoments::Corners,
        ),
        (rep, [0.1, 0.43], [0.06, 0.05], TaskMoments::Tangent),
        (way, [1.2, 0.0], [0.1, 0.1], TaskMoments::Tangent),
    ];
    for (c, mu, sigma, mode) in cases {
        let mut s = TaskSpaceSet::new(2, vec![c], vec!["c".into()]).with_moment_set(mode);
        if mode == TaskMoments::Tangent
            && matches!(s.constraints[0], TaskConstraint::Repeller { .. })
        {
            s = s.with_tangents(vec![Some(vec![0.0, 1.0])]);
        }
        let mut e = Evaluation::default();
        s.evaluate(&mu, &sigma, true, &mut e);
        let lp = e.log_probabilities[0];
        assert!(
            lp < -55.0 && lp > -85.0,
            "{mode:?}: ln F {lp} is not about ln 1e-30"
        );
        let ls = [sigma[0].ln(), sigma[1].ln()];
        let lnf = |m: [f64; 2], l: [f64; 2]| {
            let mut ev = Evaluation::default();
            s.evaluate(&m, &[l[0].exp(), l[1].exp()], false, &mut ev);
            ev.log_probabilities[0]
        };
        let h = 1e-6;
        for k in 0..2 {
            let (mut mp, mut mm) = (mu, mu);
            mp[k] += h;
            mm[k] -= h;
            let fd = (lnf(mp, ls) - lnf(mm, ls)) / (2.0 * h);
            let g = e.log_grad_mu[k];
            let norm = e.log_grad_mu[0].hypot(e.log_grad_mu[1]);
            assert!(norm > 1.0, "{mode:?}: a useful gradient, not {norm}");
            assert!(
                (fd - g).abs() <= 1e-5 * g.abs().max(1.0),
                "{mode:?} mu{k}: {g} vs {fd}"
            );
            let (mut lp_, mut lm) = (ls, ls);
            lp_[k] += h;
            lm[k] -= h;
            let fd = (lnf(mu, lp_) - lnf(mu, lm)) / (2.0 * h);
            let g = e.log_grad_log_sigma[k];
            assert!(
                (fd - g).abs() <= 1e-5 * g.abs().max(1.0),
                "{mode:?} ls{k}: {g} vs {fd}"
            );
        }
    }
}

/// A step that starts at F ≈ 10⁻³⁰, and one whose F underflows to 0, are driven to α by
/// Algorithm 1's step optimisation (the log form of the Lagrangian's term).
#[test]
fn a_step_starting_at_underflowing_f_reaches_alpha() {
    use crate::optimize::{StepOptions, StepStatus, optimize_step};
    let s = TaskSpaceSet::new(
        2,
        vec![TaskConstraint::Wall {
            normal: vec![0.0, 1.0],
            offset: 0.0,
        }],
        vec!["wall".into()],
    )
    .with_moment_set(TaskMoments::Tangent);
    for (y, what) in [(1.14, "F ≈ 1e-30"), (5.0, "F = 0 in f64")] {
        let (mu0, sigma0) = ([0.0, y], [0.1, 0.1]);
        let mut e = Evaluation::default();
        s.evaluate(&mu0, &sigma0, false, &mut e);
        assert!(e.probabilities[0] < 1e-29, "{what}: {}", e.probabilities[0]);
        let r = optimize_step(0, &s, &mu0, &sigma0, &[0.95], &StepOptions::default());
        assert!(
            matches!(r.status, StepStatus::Converged | StepStatus::MaxIters),
            "{what}: {:?} F {:?}",
            r.status,
            r.probabilities
        );
        assert!(
            r.probabilities[0] >= 0.95 - 1e-4,
            "{what}: {:?}",
            r.probabilities
        );
    }
}

#[test]
fn task_moments_keep_their_json_spelling_and_accept_axis_points() {
    let spelled = |s: &str| serde_json::from_str::<TaskMoments>(s).unwrap();
    assert_eq!(spelled("\"sigma-points\""), TaskMoments::AxisPoints);
    assert_eq!(spelled("\"axis-points\""), TaskMoments::AxisPoints);
    assert_eq!(spelled("\"tangent\""), TaskMoments::Tangent);
    assert_eq!(
        serde_json::to_string(&TaskMoments::AxisPoints).unwrap(),
        "\"sigma-points\""
    );
    assert!(serde_json::from_str::<TaskMoments>("\"sigma\"").is_err());
}
