//! The sampling verification (`optimize::verify`) against cases whose probabilities are known
//! exactly, and its verdict on task-space problems built to be solvable or infeasible; the refit
//! and the ProMP built from a Cholesky factor stay positive definite where a refactorisation
//! fails.
//!
//! Exact oracles: with identity kinematics x_t = Ψ_t w is Gaussian with the marginals of the
//! weight distribution, so a wall nᵀx ≤ b holds with probability Φ((b − nᵀμ_t)/√(nᵀΣ_t n)) and a
//! range lo < x_k < hi with Φ((hi − μ)/σ) − Φ((lo − μ)/σ); on a robot the joint ranges are exact
//! the same way (q_t is Gaussian, σ_t including the observation noise).

mod common;
#[path = "optimize_support/segment.rs"]
mod segment;

use nalgebra::{DMatrix, DVector};
use tcpromp::constraints::cdf::normal_cdf;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::promp::{initial_marginals, refit_promp};
use tcpromp::optimize::refit::{RefitOptions, RefitProblem, refit};
use tcpromp::optimize::task_space::{ProblemFile, TaskSpaceProblem, WallSpec, WaypointSpec};
use tcpromp::optimize::verify::{ConstraintKind, VerifyOptions, verify_robot};
use tcpromp::optimize::{ALPHA, Marginals};
use tcpromp::promp::{Basis, ProMp, ProMpParts};

/// Tolerances and sizes, in one place.
mod tol {
    /// Sampled against exact probabilities, in standard errors: with ≈ 100 comparisons per test,
    /// 4.5 SE keeps the chance of a false alarm below 10⁻³ (two-sided 6.8·10⁻⁶ each).
    pub const STANDARD_ERRORS: f64 = 4.5;
    /// Samples per verification in these tests.
    pub const N: usize = 20_000;
}

fn opts(seed: u64) -> VerifyOptions {
    VerifyOptions {
        n_samples: tol::N,
        seed,
        se_factor: 3.0,
    }
}

/// A 2-D problem: `n_steps` steps, 6 normalised Gaussian basis functions, prior covariance
/// `var`·I with correlation between neighbouring weights, prior mean the line (−1, 0) → (1, 0),
/// the given walls and waypoints, no obstacles.
fn problem(n_steps: usize, walls: Vec<WallSpec>, waypoints: Vec<WaypointSpec>) -> TaskSpaceProblem {
    let n_basis = 6;
    let basis = common::normalized_gaussian_basis(n_steps, n_basis);
    let mut w_mean: Vec<f64> = (0..n_basis)
        .map(|i| -1.0 + 2.0 * i as f64 / (n_basis - 1) as f64)
        .collect();
    w_mean.extend(std::iter::repeat_n(0.0, n_basis));
    let n_w = 2 * n_basis;
    let var = 0.04;
    let w_cov = (0..n_w)
        .map(|i| {
            (0..n_w)
                .map(|j| {
                    let same_dim = i / n_basis == j / n_basis;
                    match (i as i64 - j as i64).abs() {
                        0 => var,
                        1 if same_dim => 0.5 * var,
                        _ => 0.0,
                    }
                })
                .collect()
        })
        .collect();
    TaskSpaceProblem::new(ProblemFile {
        name: Some("walls".into()),
        n_dims: 2,
        basis,
        w_mean,
        w_cov,
        repellers: vec![],
        walls,
        waypoints,
        violation_probability_max: 1e-3,
    })
    .unwrap()
}

/// Exact P(nᵀx_t ≤ b) at every step for the weights (μ_w, Σ_w).
fn wall_exact(
    p: &TaskSpaceProblem,
    w: &WallSpec,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
) -> Vec<f64> {
    let k_b = p.n_basis();
    (0..p.n_steps())
        .map(|t| {
            // a = the weights' coefficients of nᵀx_t.
            let mut a = DVector::zeros(2 * k_b);
            for k in 0..2 {
                for i in 0..k_b {
                    a[k * k_b + i] = w.normal[k] * p.basis[(t, i)];
                }
            }
            let m = a.dot(mean);
            let s = (a.transpose() * cov * &a)[0].sqrt();
            normal_cdf((w.offset - m) / s)
        })
        .collect()
}

#[test]
fn wall_and_range_probabilities_match_the_exact_gaussian_values_within_their_standard_errors() {
    let wall = WallSpec {
        normal: vec![0.3, 1.0],
        offset: 0.12,
    };
    let p = problem(15, vec![wall.clone()], vec![]);
    let v = p.verify(&p.w_mean, &p.w_cov, &opts(11)).unwrap();
    let exact = wall_exact(&p, &wall, &p.w_mean, &p.w_cov);
    let m = p.marginals_of(&p.w_mean, &p.w_cov).unwrap();
    let ranges = p.prior_ranges();
    let mut compared = 0;
    for s in &v.steps {
        let t = s.step;
        for (j, label) in s.labels.iter().enumerate() {
            let truth = if label == "wall 0" {
                exact[t]
            } else if let Some(k) = label.strip_prefix("range x") {
                let k: usize = k.parse().unwrap();
                let (lo, hi) = ranges[t][k];
                let (mu, sd) = (m.mu[(t, k)], m.sigma[(t, k)]);
                normal_cdf((hi - mu) / sd) - normal_cdf((lo - mu) / sd)
            } else {
                panic!("unexpected constraint {label}")
            };
            let se = (truth * (1.0 - truth) / tol::N as f64).sqrt();
            assert!(
                (s.probability[j] - truth).abs() <= tol::STANDARD_ERRORS * se,
                "step {t} {label}: sampled {} exact {truth} (SE {se})",
                s.probability[j]
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 15 * 3);
    // The wall cuts the prior: somewhere it holds with much less than α, so the verdict fails
    // and names the wall; the union over steps is at least the largest per-step share.
    assert!(exact.iter().any(|e| *e < 0.9), "{exact:?}");
    assert!(!v.passed);
    assert!(v.shortfalls.iter().any(|f| f.constraint == "wall 0"));
    let r = v.kind(ConstraintKind::Wall).unwrap();
    assert!(r.union_violation_rate + 1e-12 >= r.step_violation_max);
    assert!(r.step_violation_sum + 1e-12 >= r.union_violation_rate);
}

#[test]
fn a_solvable_wall_problem_passes_and_its_samples_respect_the_bound() {
    // The wall cuts into the prior's 2σ band by about one σ: Algorithm 1 can shift and narrow
    // the steps that violate it.
    let wall = WallSpec {
        normal: vec![0.0, 1.0],
        offset: 0.2,
    };
    let p = problem(15, vec![wall.clone()], vec![]);
    let before = p.verify(&p.w_mean, &p.w_cov, &opts(3)).unwrap();
    assert!(!before.passed, "the prior must violate the wall");
    let r = p
        .run_ours(&Algorithm1Options::default(), tol::N, 5)
        .unwrap();
    eprintln!(
        "estimate {}, verdict {}, shortfalls {:?}",
        r.estimated_all_feasible, r.verification.passed, r.verification.shortfalls
    );
    assert!(r.verification.passed, "{:?}", r.verification.shortfalls);
    // The samples respect the bound: the exact per-step probability of the optimised
    // distribution is α at worst, up to the 3 SE the verdict allows.
    let mean = DVector::from_vec(r.w_mean.clone());
    let n = mean.len();
    let cov = DMatrix::from_fn(n, n, |i, j| r.w_cov[i][j]);
    let se_alpha = (ALPHA * (1.0 - ALPHA) / tol::N as f64).sqrt();
    for (t, e) in wall_exact(&p, &wall, &mean, &cov).iter().enumerate() {
        assert!(
            *e >= ALPHA - tol::STANDARD_ERRORS * se_alpha,
            "step {t}: exact {e}"
        );
    }
}

#[test]
fn a_problem_built_to_be_infeasible_fails_the_verification() {
    // The range constraints keep each dimension within the prior's μ ± 2σ with 95 %; a wall
    // 5σ below the prior's mean at every step (y ≤ −5σ) cannot hold with 95 % as well.
    let sd = 0.2 * 0.8; // σ of y is below √0.04 · (the basis row norm ≤ 1)
    let wall = WallSpec {
        normal: vec![0.0, 1.0],
        offset: -5.0 * sd,
    };
    let p = problem(11, vec![wall], vec![]);
    let r = p
        .run_ours(&Algorithm1Options::default(), tol::N, 7)
        .unwrap();
    assert!(!r.verification.passed);
    assert!(!r.verification.shortfalls.is_empty());
    let steps: Vec<usize> = r.verification.shortfalls.iter().map(|f| f.step).collect();
    assert!(!steps.is_empty());
    for f in &r.verification.shortfalls {
        assert!(f.probability < f.alpha - 3.0 * f.standard_error, "{f:?}");
    }
}

#[test]
fn waypoints_are_checked_at_their_step_only() {
    let wp = WaypointSpec {
        step: 10,
        point: vec![1.0, 0.0],
        tolerance: 0.05,
    };
    let p = problem(11, vec![], vec![wp]);
    let v = p.verify(&p.w_mean, &p.w_cov, &opts(2)).unwrap();
    for s in &v.steps {
        assert_eq!(s.labels.iter().any(|l| l == "waypoint 0"), s.step == 10);
    }
    // The prior's end spreads over ≈ 0.2 m: the 5 cm waypoint fails, at step 10 only.
    assert!(!v.passed);
    assert!(
        v.shortfalls
            .iter()
            .all(|f| f.step == 10 && f.kind == ConstraintKind::Waypoint),
        "{:?}",
        v.shortfalls
    );
}

/// A lower-triangular factor whose product has no Cholesky factor in rounding: the diagonal
/// spans 1 … 1e-9 under O(1) off-diagonal entries (condition number ≈ 10¹⁸; whether the
/// factorisation of the product fails depends on rounding, and for this one it does).
fn ill_conditioned_factor(n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            10f64.powf(-9.0 * i as f64 / (n - 1) as f64)
        } else if j < i {
            0.3 + 0.1 * ((i * 7 + j * 3) % 5) as f64
        } else {
            0.0
        }
    })
}

#[test]
fn a_promp_from_a_factor_is_positive_definite_where_its_covariance_does_not_factorise() {
    let basis = Basis::new(6, 0.7).unwrap();
    let l = ill_conditioned_factor(12);
    let cov = &l * l.transpose();
    let mean = DVector::from_fn(12, |i, _| 0.1 * i as f64);
    let parts = ProMpParts {
        basis,
        dof_names: vec!["a".to_string(), "b".to_string()],
        n_steps: 20,
        w_mean: mean,
        noise_var: vec![1e-8; 2],
        n_demos: 0,
    };
    let new = ProMp::new(parts.clone(), cov);
    assert!(
        new.is_err(),
        "the product must not factorise in rounding for this test"
    );
    let p = ProMp::from_factor(parts, l.clone()).unwrap();
    assert_eq!(p.w_cov_factor(), &l);
    // Save → load keeps the factor, so the file loads although its w_cov does not factorise.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json");
    p.save(&path).unwrap();
    let back = ProMp::load(&path).unwrap();
    assert_eq!(back, p);
    // A factor with a non-positive diagonal or entries above it is refused.
    let from_factor = |factor: DMatrix<f64>| {
        let names = vec!["a".into(), "b".into()];
        let basis = Basis::new(6, 0.7).unwrap();
        let parts = ProMpParts {
            basis,
            dof_names: names,
            n_steps: 20,
            w_mean: DVector::zeros(12),
            noise_var: vec![0.0; 2],
            n_demos: 0,
        };
        ProMp::from_factor(parts, factor)
    };
    let mut bad = l.clone();
    bad[(3, 3)] = 0.0;
    let e = from_factor(bad);
    assert!(
        matches!(e, Err(tcpromp::Error::NotPositiveDefinite { .. })),
        "{e:?}"
    );
    let mut upper = l;
    upper[(0, 5)] = 1e-3;
    let e = from_factor(upper);
    assert!(
        matches!(e, Err(tcpromp::Error::InvalidInput { .. })),
        "{e:?}"
    );
}

#[test]
fn the_refit_of_a_near_singular_prior_returns_a_valid_cholesky_factor() {
    // A rank-2 prior block per dof (two demonstrations' directions) plus a 1e-10 floor, and
    // targets that shrink some steps to the noise floor: the refitted blocks shrink by up to
    // `max_shrink`, which a factorisation of M Mᵀ need not survive; M itself always is a factor.
    let (n_steps, n_basis, n_dofs) = (20, 8, 2);
    let basis = Basis::new(n_basis, 0.7).unwrap();
    let psi = basis.matrix(n_steps);
    let n_w = n_dofs * n_basis;
    let u = DMatrix::from_fn(n_w, 2, |i, j| ((i * (j + 2)) as f64 * 0.7).sin());
    let mut cov0 = &u * u.transpose() * 0.05;
    for i in 0..n_w {
        cov0[(i, i)] += 1e-10;
    }
    let noise = vec![1e-12; n_dofs];
    let parts = ProMpParts {
        basis,
        dof_names: vec!["a".into(), "b".into()],
        n_steps,
        w_mean: DVector::zeros(n_w),
        noise_var: noise.clone(),
        n_demos: 2,
    };
    let prior = ProMp::new(parts, cov0.clone()).unwrap();
    let m0 = initial_marginals(&prior).unwrap();
    let mut sigma = m0.sigma.clone();
    for t in 5..9 {
        for k in 0..n_dofs {
            sigma[(t, k)] *= 1e-4;
        }
    }
    let targets = Marginals::new(m0.mu.clone(), sigma).unwrap();
    let r = refit(
        &RefitProblem {
            basis: &psi,
            w_mean0: prior.w_mean(),
            w_cov0: &cov0,
            noise_var: &noise,
            targets: &targets,
        },
        &RefitOptions::default(),
    )
    .unwrap();
    let f = &r.w_cov_factor;
    for j in 0..n_w {
        assert!(f[(j, j)] > 0.0, "diagonal {j}: {}", f[(j, j)]);
        for i in 0..j {
            assert!(f[(i, j)] == 0.0, "({i}, {j}) above the diagonal");
        }
    }
    let prod = f * f.transpose();
    assert!((&prod - &r.w_cov).amax() <= 1e-12 * r.w_cov.amax());
    // The whole path: the optimised ProMP is built, and the residuals are reported.
    let (opt, r2) = refit_promp(&prior, &targets, &RefitOptions::default()).unwrap();
    assert!(r2.sigma_residual_max.is_finite() && r2.mean_residual_max.is_finite());
    assert_eq!(opt.w_cov_factor(), &r2.w_cov_factor);
}

#[test]
fn robot_joint_ranges_are_verified_against_their_exact_probability() {
    // Shipped with the repository: a missing file is a failure, not a skip.
    assert!(
        segment::scene_path().exists(),
        "scenes/three_obstacles.toml is missing"
    );
    let (promp, task) = segment::segment(-0.03);
    let initial = initial_marginals(&promp).unwrap();
    let v = verify_robot(
        &promp,
        &task,
        &initial,
        &VerifyOptions {
            n_samples: 10_000,
            seed: 3,
            se_factor: 3.0,
        },
    )
    .unwrap();
    let sets = task.for_steps(&initial.mu, &initial.sigma).unwrap();
    let mut compared = 0;
    for (s, set) in v.steps.iter().zip(&sets) {
        for (j, r) in set.joint_ranges().iter().enumerate() {
            let (mu, sd) = (initial.mu[(s.step, r.dof)], initial.sigma[(s.step, r.dof)]);
            let truth = normal_cdf((r.upper - mu) / sd) - normal_cdf((r.lower - mu) / sd);
            let se = (truth * (1.0 - truth) / 10_000.0).sqrt().max(1e-4);
            assert!(
                (s.probability[j] - truth).abs() <= tol::STANDARD_ERRORS * se,
                "step {} {}: sampled {} exact {truth}",
                s.step,
                s.labels[j],
                s.probability[j]
            );
            compared += 1;
        }
    }
    assert!(compared >= 7 * 30, "{compared}");
    // The prior's 1 mm end waypoint is a feature step of this problem (method.md §5: the
    // redundant arm reaches it with different elbows); whatever the sampled verdict, the
    // repeller pairs are all listed with the kind Repeller.
    assert!(v.kind(ConstraintKind::Repeller).is_some());
}
