//! One dof's covariance block by the stationary family ([`super::CovarianceFit::Stationary`]):
//! the optimum of the block fit's own objective, found in the T-parameter family that holds
//! every stationary point of it.
//!
//! The block objective (module header of [`super`], "Covariance"), in the prior block's
//! coordinates X = L⁻¹ Σ_kk L⁻ᵀ, is f(X) = ½ Σ_t r_t² + β KL with r_t = ½ ln(v_t/τ_t),
//! v_t = b_tᵀ X b_t + σ_n² and KL = ½ [tr X − K − ln det X]. It sees X only through the T
//! functionals b_tᵀ X b_t and the KL, and its stationarity condition
//! ∂f/∂X = Σ_t r_t/(2 v_t) b_t b_tᵀ + ½ β (I − X⁻¹) = 0 says
//! X⁻¹ = I + Σ_t d_t b_t b_tᵀ with d_t = r_t / (β v_t): every stationary point (the optimum the
//! packed-factor L-BFGS of [`super::CovarianceFit::BlockLbfgs`] approaches) is the prior block
//! conditioned on one virtual observation per step, of precision d_t of either sign. So the fit
//! is solved over d ∈ R^T on the domain W = I + Bᵀ D B ≻ 0 (outside it f = +∞; at its boundary
//! tr X, hence f, grows without bound).
//!
//! With S = B W⁻¹ Bᵀ (the steps' noise-free covariance), P = S ∘ S and e_t = r_t/v_t − β d_t
//! (zero exactly at a stationary point): ∂v_s/∂d_t = −P_st, the gradient is g = −½ P e and the
//! Hessian H = S ∘ (S E S) + ½ P C P + ½ β P (E = diag(e), C = diag((½ − r_t)/v_t²)). The solver
//! is Levenberg–Marquardt with that exact Hessian: the step −(H + μ D⁻²)⁻¹ g (D the inverse
//! square root of the diagonal of the Gauss–Newton part ¼ P V⁻² P + ½ β P), μ raised ×10 while
//! H + μ D⁻² has no Cholesky factor or the trial point gains less than 10⁻⁴ of the model's
//! predicted decrease — every trial outside the domain (W without a Cholesky factor) is such a
//! point — lowered ×10 after a step that gains more than ¾ of it, doubled after one that gains
//! less than ¼. Stops when
//! max_t |r_t − β d_t v_t| (dimensionless) ≤ [`STATIONARY_TOL`]. Only K × K (W, its factor) and
//! T × T (S, H) matrices appear.
//!
//! Where it converges, and where it does not: on small, well-conditioned blocks it reaches the
//! optimum in a few tens of iterations (the unit test: the same objective and block as the
//! packed-factor L-BFGS run to 20 000 iterations). On the Table 4 blocks (15 demonstrations, so
//! a prior of rank 14 plus the 10⁻⁸ floor over 35 basis functions, β = 10⁻⁴) the optimum lies far
//! out along a valley (inflation along directions no demonstration moved in): neither 50 of
//! these iterations nor 2000 of the packed L-BFGS reach it, and the 100-iteration L-BFGS is the
//! lower objective at the same cost (BENCHMARKS.md, session 9, `t4refit`), so this fit is an
//! option, not the default.
//!
//! The factor: X = W⁻¹ = C Cᵀ with C = V⁻ᵀ lower triangular, for the upper-triangular V with
//! V Vᵀ = W from a Cholesky of W with its rows and columns reversed; V's diagonal is positive,
//! so C's is, and the block L C Cᵀ Lᵀ is positive definite by construction.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | B = Ψ L | `b` | whitened basis of the dof, `n_steps × n_basis` |
//! | τ_t | `target` | target total variance (raised where unreachable) |
//! | d_t | `d` | precision of step t's virtual observation (either sign) |
//! | W = I + Bᵀ D B | `w` | X⁻¹, the block's precision in the prior's coordinates |
//! | S = B W⁻¹ Bᵀ | `s` | the steps' noise-free covariance |
//! | v_t, r_t | `v`, `r` | model variance S_tt + σ_n², log-σ residual ½ ln(v_t/τ_t) |
//! | e_t | `e` | r_t/v_t − β d_t (stationarity residual) |
//! | P = S ∘ S | `p` | −∂v/∂d |
//! | C = V⁻ᵀ | `c` | the block's factor in the prior's coordinates |

use super::*;

/// Tolerance of the stationarity test: max_t |r_t − β d_t v_t| (the log-σ residual against what
/// the stationary family asks of it, dimensionless).
pub const STATIONARY_TOL: f64 = 1e-9;

/// Trials (a step of the model with some shift μ) per accepted step, the budget of the whole
/// solve: `MAX_TRIALS_PER_ITER` × [`RefitOptions::newton_max_iters`].
const MAX_TRIALS_PER_ITER: usize = 4;

/// The scaled Gauss–Newton model of one iteration.
struct Model {
    /// D H D (unit diagonal), D = diag(`scale`).
    hs: DMatrix<f64>,
    /// D g.
    gs: DVector<f64>,
    /// D.
    scale: DVector<f64>,
}

impl Model {
    /// The step Δ = −D (D H D + μ I)⁻¹ D g and the model's predicted decrease −gᵀΔ − ½ ΔᵀHΔ,
    /// `None` when the shifted matrix has no Cholesky factor.
    fn step(&self, mu: f64) -> Option<(DVector<f64>, f64)> {
        let mut shifted = self.hs.clone();
        for i in 0..shifted.nrows() {
            shifted[(i, i)] += mu;
        }
        let y = -shifted.cholesky()?.solve(&self.gs);
        if !y.iter().all(|x| x.is_finite()) {
            return None;
        }
        let predicted = -self.gs.dot(&y) - 0.5 * (&self.hs * &y).dot(&y);
        Some((y.component_mul(&self.scale), predicted))
    }
}

/// One evaluation of the objective at d.
struct Eval {
    /// f(d).
    f: f64,
    /// r_t.
    r: DVector<f64>,
    /// v_t.
    v: DVector<f64>,
    /// S = B W⁻¹ Bᵀ.
    s: DMatrix<f64>,
}

/// The block objective over the stationary family (module header) for the whitened basis `b`.
pub(super) struct StationaryFit<'a> {
    /// B = Ψ L, `n_steps × n_basis`.
    pub(super) b: &'a DMatrix<f64>,
    /// σ_n².
    pub(super) noise: f64,
    /// τ_t (total variance).
    pub(super) target: &'a DVector<f64>,
    /// β (> 0).
    pub(super) kl_weight: f64,
}

impl StationaryFit<'_> {
    /// W = I + Bᵀ D B, symmetric.
    fn precision(&self, d: &DVector<f64>) -> DMatrix<f64> {
        let (nt, n) = self.b.shape();
        let mut db = self.b.clone();
        for t in 0..nt {
            db.row_mut(t).scale_mut(d[t]);
        }
        let mut w = self.b.tr_mul(&db);
        for i in 0..n {
            w[(i, i)] += 1.0;
        }
        (&w + w.transpose()) * 0.5
    }

    /// f at d, or `None` outside the domain (W without a Cholesky factor, a non-finite or
    /// non-positive model variance).
    fn evaluate(&self, d: &DVector<f64>) -> Option<Eval> {
        let n = self.b.ncols();
        let chol = self.precision(d).cholesky()?;
        let l = chol.l();
        // Z = l⁻¹ Bᵀ, S = Zᵀ Z = B W⁻¹ Bᵀ.
        let z = l.solve_lower_triangular(&self.b.transpose())?;
        let s = z.tr_mul(&z);
        let v = DVector::from_fn(s.nrows(), |t, _| s[(t, t)] + self.noise);
        if v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return None;
        }
        let r = DVector::from_fn(v.len(), |t, _| 0.5 * (v[t] / self.target[t]).ln());
        // KL = ½ [tr X − K − ln det X], X = W⁻¹ = l⁻ᵀ l⁻¹: tr X = |l⁻¹|²_F, ln det X = −2 Σ ln l_ii.
        let linv = l.solve_lower_triangular(&DMatrix::identity(n, n))?;
        let log_det_w: f64 = 2.0 * (0..n).map(|i| l[(i, i)].ln()).sum::<f64>();
        let kl = 0.5 * (linv.norm_squared() - n as f64 + log_det_w);
        let f = 0.5 * r.norm_squared() + self.kl_weight * kl;
        f.is_finite().then_some(Eval { f, r, v, s })
    }

    /// f and its gradient g = −½ (S ∘ S) e at d (`None` outside the domain); for the tests.
    #[cfg(test)]
    pub(super) fn value_and_gradient(&self, d: &DVector<f64>) -> Option<(f64, DVector<f64>)> {
        let ev = self.evaluate(d)?;
        let e = self.stationarity(&ev, d).0;
        let p = ev.s.component_mul(&ev.s);
        Some((ev.f, -0.5 * p * e))
    }

    /// e_t = r_t/v_t − β d_t and max_t |e_t| v_t.
    fn stationarity(&self, ev: &Eval, d: &DVector<f64>) -> (DVector<f64>, f64) {
        let e = DVector::from_fn(d.len(), |t, _| ev.r[t] / ev.v[t] - self.kl_weight * d[t]);
        let worst = e
            .iter()
            .zip(ev.v.iter())
            .map(|(e, v)| (e * v).abs())
            .fold(0.0, f64::max);
        (e, worst)
    }

    /// Minimises f over d from d = 0 (the prior) by Levenberg–Marquardt (module header): at most
    /// `max_iters` accepted steps and [`MAX_TRIALS_PER_ITER`] times as many trials; returns d, the
    /// accepted steps and the status.
    pub(super) fn solve(&self, max_iters: usize) -> (DVector<f64>, usize, LbfgsStatus) {
        let nt = self.b.nrows();
        let mut d = DVector::zeros(nt);
        let Some(mut ev) = self.evaluate(&d) else {
            return (d, 0, LbfgsStatus::LineSearchFailed);
        };
        let mut mu = 1e-3;
        let mut trials = 0;
        for it in 0..max_iters {
            let (e, worst) = self.stationarity(&ev, &d);
            if worst <= STATIONARY_TOL {
                return (d, it, LbfgsStatus::Converged);
            }
            let model = self.model(&ev, &e);
            let mut accepted = false;
            while trials < MAX_TRIALS_PER_ITER * max_iters {
                trials += 1;
                let Some((step, predicted)) = model.step(mu) else {
                    mu *= 10.0;
                    continue;
                };
                let trial = &d + &step;
                let actual = self.evaluate(&trial);
                let ratio = actual.as_ref().map_or(-1.0, |a| (ev.f - a.f) / predicted);
                if ratio > 1e-4 {
                    d = trial;
                    ev = actual.expect("ratio > 0 only with a value");
                    mu = if ratio > 0.75 {
                        (mu / 10.0).max(1e-12)
                    } else if ratio < 0.25 {
                        mu * 2.0
                    } else {
                        mu
                    };
                    accepted = true;
                    break;
                }
                if predicted.is_nan() || predicted <= 0.0 || mu > 1e16 {
                    break;
                }
                mu *= 10.0;
            }
            if !accepted {
                // No decrease even for a short step: d is the numerical optimum (f's rounding)
                // or the trial budget is spent.
                let status = if self.stationarity(&ev, &d).1 <= STATIONARY_TOL {
                    LbfgsStatus::Converged
                } else if trials >= MAX_TRIALS_PER_ITER * max_iters {
                    LbfgsStatus::MaxIters
                } else {
                    LbfgsStatus::LineSearchFailed
                };
                return (d, it, status);
            }
        }
        let status = if self.stationarity(&ev, &d).1 <= STATIONARY_TOL {
            LbfgsStatus::Converged
        } else {
            LbfgsStatus::MaxIters
        };
        (d, max_iters, status)
    }

    /// The Newton model at the current point: the exact Hessian
    /// H = S ∘ (S E S) + ½ P C P + ½ β P (E = diag(e), C = diag((½ − r_t)/v_t²)) and g = −½ P e,
    /// scaled by the diagonal of the Gauss–Newton part ¼ P V⁻² P + ½ β P (positive).
    fn model(&self, ev: &Eval, e: &DVector<f64>) -> Model {
        let nt = e.len();
        let s = &ev.s;
        let p = s.component_mul(s);
        let mut pc = p.clone();
        for j in 0..nt {
            pc.column_mut(j)
                .scale_mut((0.5 - ev.r[j]) / (ev.v[j] * ev.v[j]));
        }
        let mut se = s.clone();
        for j in 0..nt {
            se.column_mut(j).scale_mut(e[j]);
        }
        let ses = &se * s;
        let mut h = s.component_mul(&ses) + (&pc * &p + &p * self.kl_weight) * 0.5;
        h = (&h + h.transpose()) * 0.5;
        let g = -0.5 * (&p * e);
        let scale = DVector::from_fn(nt, |t, _| {
            let gn: f64 = (0..nt)
                .map(|u| p[(t, u)] * p[(t, u)] * 0.25 / (ev.v[u] * ev.v[u]))
                .sum::<f64>()
                + 0.5 * self.kl_weight * p[(t, t)];
            if gn > 0.0 && gn.is_finite() {
                1.0 / gn.sqrt()
            } else {
                1.0
            }
        });
        let hs = DMatrix::from_fn(nt, nt, |i, j| scale[i] * h[(i, j)] * scale[j]);
        let gs = DVector::from_fn(nt, |t, _| scale[t] * g[t]);
        Model { hs, gs, scale }
    }

    /// The lower-triangular C with C Cᵀ = W⁻¹ at d and a positive diagonal (module header), or
    /// `None` when W has no factor.
    pub(super) fn factor(&self, d: &DVector<f64>) -> Option<DMatrix<f64>> {
        let w = self.precision(d);
        let n = w.nrows();
        let rev = DMatrix::from_fn(n, n, |i, j| w[(n - 1 - i, n - 1 - j)]);
        let r = rev.cholesky()?.unpack();
        // V = E R E is upper triangular with V Vᵀ = W; C = V⁻ᵀ.
        let vt = DMatrix::from_fn(n, n, |i, j| r[(n - 1 - j, n - 1 - i)]);
        let mut c = vt.solve_lower_triangular(&DMatrix::identity(n, n))?;
        c.fill_upper_triangle(0.0, 1);
        (0..n)
            .all(|i| c[(i, i)] > 0.0 && c[(i, i)].is_finite())
            .then_some(c)
    }
}

/// The factor C of the stationary fit on the whitened basis `b`, with its Newton iterations,
/// status and number of raised targets.
pub(super) fn stationary_factor(block: Block, opts: &RefitOptions) -> Result<Factor> {
    let Block {
        b,
        noise,
        sigma_target,
        k,
    } = block;
    let (target, raised) = block::raised_targets(b, noise, sigma_target, opts);
    if !(opts.kl_weight > 0.0 && opts.kl_weight.is_finite()) {
        return Err(Error::invalid(
            "kl_weight",
            format!(
                "the stationary covariance fit needs β > 0 (got {})",
                opts.kl_weight
            ),
        ));
    }
    let fit = StationaryFit {
        b,
        noise,
        target: &target,
        kl_weight: opts.kl_weight,
    };
    let (d, iterations, status) = fit.solve(opts.newton_max_iters);
    let c = fit.factor(&d).ok_or_else(|| Error::NotPositiveDefinite {
        what: format!("the refitted block {k} of the weight covariance Σ_w*"),
        reason: "its precision I + Bᵀ D B has no Cholesky factor in rounding".into(),
    })?;
    Ok(Factor {
        c,
        iterations,
        status,
        raised,
    })
}

#[cfg(test)]
mod tests {
    use super::super::block::fit_block;
    use super::*;

    /// A rank-3 prior block plus a small floor over `n` basis functions at `nt` steps (like one
    /// learned from few demonstrations), its factor and the whitened basis.
    fn prior(nt: usize, n: usize) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let basis = DMatrix::from_fn(nt, n, |t, i| {
            (-(t as f64 / (nt - 1) as f64 - i as f64 / (n - 1) as f64).powi(2) * 40.0).exp()
        });
        let a = DMatrix::from_fn(n, 3, |i, j| ((i * (j + 2)) as f64 * 0.37).sin());
        let cov = &a * a.transpose() * 0.01 + DMatrix::identity(n, n) * 1e-6;
        let l = cov.cholesky().unwrap().unpack();
        let b = &basis * &l;
        (basis, l, b)
    }

    /// Targets: the prior's σ, some steps shrunk, one grown.
    fn targets(b: &DMatrix<f64>, noise: f64) -> Vec<f64> {
        let mut s: Vec<f64> = (0..b.nrows())
            .map(|t| (b.row(t).norm_squared() + noise).sqrt())
            .collect();
        for (t, f) in [(2, 0.4), (3, 0.6), (5, 1.3), (6, 0.8)] {
            s[t] *= f;
        }
        s
    }

    #[test]
    fn gradient_matches_central_differences() {
        let (_, _, b) = prior(8, 10);
        let noise = 1e-6;
        let target = DVector::from_fn(8, |t, _| 1e-3 * (1.0 + 0.3 * t as f64));
        let fit = StationaryFit {
            b: &b,
            noise,
            target: &target,
            kl_weight: 0.05,
        };
        // d of both signs (the domain holds it: W stays positive definite).
        let d = DVector::from_fn(8, |t, _| 40.0 * ((t * 5 % 7) as f64 - 2.5));
        let (_, g) = fit.value_and_gradient(&d).expect("inside the domain");
        for t in 0..8 {
            let h = 1e-3;
            let mut dp = d.clone();
            dp[t] += h;
            let fp = fit.value_and_gradient(&dp).unwrap().0;
            dp[t] -= 2.0 * h;
            let fm = fit.value_and_gradient(&dp).unwrap().0;
            let fd = (fp - fm) / (2.0 * h);
            assert!(
                (fd - g[t]).abs() < 1e-6 * (g.amax() + 1e-12),
                "d_{t}: {} vs {fd}",
                g[t]
            );
        }
        // Outside the domain: no value (W indefinite).
        let far = DVector::from_element(8, -1e9);
        assert!(fit.value_and_gradient(&far).is_none());
    }

    #[test]
    fn the_newton_optimum_is_the_converged_block_lbfgs_optimum() {
        let (basis, l, b) = prior(8, 10);
        let noise = 1e-7;
        let sigma = targets(&b, noise);
        let kl_weight = 1e-2;
        // The symmetric objective (w₊ = 1), the one whose stationary points the family holds.
        let newton = RefitOptions {
            covariance: CovarianceFit::Stationary,
            kl_weight,
            above_weight: 1.0,
            ..RefitOptions::default()
        };
        let mut long = RefitOptions {
            kl_weight,
            above_weight: 1.0,
            ..RefitOptions::default()
        };
        long.lbfgs.max_iters = 20_000;
        long.lbfgs.grad_tol = 1e-14;
        long.lbfgs.cost_tol = 0.0;
        let ours = fit_block(&basis, l.clone(), noise, &sigma, &newton, 0).unwrap();
        let slow = fit_block(&basis, l.clone(), noise, &sigma, &long, 0).unwrap();
        assert_eq!(ours.status, LbfgsStatus::Converged);
        assert!(ours.iterations <= 30, "{} iterations", ours.iterations);
        // The same objective (the L-BFGS one from above, never below the optimum by more than
        // rounding) and the same block.
        assert!(
            ours.objective <= slow.objective + 1e-12,
            "newton {} vs L-BFGS {} after {} iterations",
            ours.objective,
            slow.objective,
            slow.iterations
        );
        assert!(
            slow.objective - ours.objective < 1e-7 * slow.objective.abs().max(1e-12),
            "newton {} vs L-BFGS {}",
            ours.objective,
            slow.objective
        );
        let (a, z) = (
            &ours.lc * ours.lc.transpose(),
            &slow.lc * slow.lc.transpose(),
        );
        assert!((&a - &z).amax() < 1e-4 * z.amax(), "{}", (&a - &z).amax());
        // And not the prior: the fit moved (the default 100 iterations stop short of it).
        let capped = fit_block(
            &basis,
            l.clone(),
            noise,
            &sigma,
            &RefitOptions {
                kl_weight,
                ..RefitOptions::default()
            },
            0,
        )
        .unwrap();
        assert!(capped.objective >= ours.objective - 1e-12);
        let prior_obj =
            block::block_objective(&b, noise, &sigma, &newton, &DMatrix::identity(10, 10));
        assert!(
            ours.objective < prior_obj,
            "{} vs prior {prior_obj}",
            ours.objective
        );
    }

    #[test]
    fn the_factor_is_lower_triangular_with_a_positive_diagonal_also_for_negative_d() {
        let (_, _, b) = prior(8, 10);
        let target = DVector::from_element(8, 1.0);
        let fit = StationaryFit {
            b: &b,
            noise: 0.0,
            target: &target,
            kl_weight: 1.0,
        };
        for d in [
            DVector::from_fn(8, |t, _| if t % 2 == 0 { 5e3 } else { -20.0 }),
            DVector::from_element(8, 1e6),
        ] {
            let c = fit.factor(&d).expect("W positive definite");
            let w = fit.precision(&d);
            for i in 0..10 {
                assert!(c[(i, i)] > 0.0);
                assert!((i + 1..10).all(|j| c[(i, j)] == 0.0));
            }
            // C Cᵀ = W⁻¹.
            let back = &w * (&c * c.transpose());
            assert!((back - DMatrix::identity(10, 10)).amax() < 1e-8);
        }
        // W indefinite: no factor, an error of the fit and never a NaN block.
        assert!(fit.factor(&DVector::from_element(8, -1e9)).is_none());
    }

    #[test]
    fn the_iteration_budget_holds_and_unchanged_targets_keep_the_prior() {
        let (basis, l, b) = prior(8, 10);
        let noise = 1e-7;
        let sigma = targets(&b, noise);
        let opts = RefitOptions {
            covariance: CovarianceFit::Stationary,
            newton_max_iters: 1,
            ..RefitOptions::default()
        };
        let r = fit_block(&basis, l.clone(), noise, &sigma, &opts, 0).unwrap();
        assert_eq!(r.iterations, 1);
        assert_eq!(r.status, LbfgsStatus::MaxIters);
        let same: Vec<f64> = (0..8)
            .map(|t| (b.row(t).norm_squared() + noise).sqrt())
            .collect();
        let r = fit_block(&basis, l.clone(), noise, &same, &opts, 0).unwrap();
        assert_eq!((r.iterations, r.status), (0, LbfgsStatus::Converged));
        assert!((&r.lc - &l).amax() < 1e-12 * l.amax());
        // β = 0 has no stationary family: an error naming it, not a panic.
        let zero = RefitOptions {
            kl_weight: 0.0,
            ..opts
        };
        assert!(fit_block(&basis, l, noise, &sigma, &zero, 0).is_err());
    }
}
