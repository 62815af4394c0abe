//! The two loops of Optimisation 1 at one step ([`optimize_step`]): L-BFGS rounds on the
//! [`Lagrangian`] and the multiplier updates of [`super::Schedule`], with the dual Newton target
//! of the default schedule.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | r_j | `probit_residual` | the shortfall α_j − F_j linearised on the probit scale |
//! | λ' | `dual_newton_target` | the dual Newton target over λ' ≥ floor |
//! | S = G H⁻¹ Gᵀ | `s` | sensitivity ∂F/∂λ of the inner minimiser θ(λ) |
//! | D, η_j, α_j | `StepContext` | the step's fixed data; the schedules' pieces are its methods |

use super::lagrangian::term_row;
use super::*;

/// A DualNewton round that met every constraint, kept to take back a later step.
struct FeasibleRound {
    theta: Vec<f64>,
    probs: Vec<f64>,
    memory: LbfgsMemory,
    lambda: Vec<f64>,
}

/// Below this ‖D^½ g_j‖₂ a constraint has no gradient: its multiplier does not move θ.
const NO_GRADIENT: f64 = 1e-9;
/// Sweeps of projected Gauss–Seidel on the dual model.
const QP_SWEEPS: usize = 200;

/// The shortfall α − F linearised on the probit scale: φ(z)·(Φ⁻¹(α) − z), z = Φ⁻¹(F). A step
/// ΔF = φ(z)·Δz that closes it makes z, not F, move linearly, which matches how tail
/// probabilities respond (F = Φ(z) with z ≈ linear in θ for a Gaussian margin). Falls back to
/// α − F where Φ⁻¹ is not finite.
fn probit_residual(alpha: f64, p: f64) -> f64 {
    let probit = |q: f64| -std::f64::consts::SQRT_2 * erfc_inv(2.0 * q);
    if p > 1e-300 && p < 1.0 - 1e-15 {
        let z = probit(p);
        let r = normal_pdf(z) * (probit(alpha) - z);
        if r.is_finite() {
            return r;
        }
    }
    alpha - p
}

/// The dual Newton target λ' ≥ `floor` that maximises (α − F)ᵀΔ − ½ ΔᵀSΔ, Δ = λ' − λ, over the
/// constraints in `free` (others keep λ). `s` is row-major `m × m`.
fn dual_newton_target(
    s: &[f64],
    residual: &[f64],
    lambda: &[f64],
    free: &[bool],
    floor: f64,
) -> Vec<f64> {
    let m = lambda.len();
    let max_diag = (0..m)
        .filter(|&j| free[j])
        .fold(0.0f64, |acc, j| acc.max(s[j * m + j]));
    let ridge = 1e-10 * max_diag;
    let mut delta = vec![0.0; m];
    for _ in 0..QP_SWEEPS {
        let mut change = 0.0f64;
        for j in (0..m).filter(|&j| free[j]) {
            let sd: f64 = (0..m).map(|i| s[j * m + i] * delta[i]).sum();
            let d_jj = s[j * m + j] + ridge;
            let new = (delta[j] + (residual[j] - sd) / d_jj).max(floor - lambda[j]);
            change = change.max((new - delta[j]).abs() / (lambda[j] + new).abs().max(floor));
            delta[j] = new;
        }
        if change <= 1e-12 {
            break;
        }
    }
    lambda.iter().zip(&delta).map(|(l, d)| l + d).collect()
}

/// The fixed data of one step's optimisation ([`optimize_step`]): sizes, α, D (the inverse KL
/// Hessian at the prior), the per-constraint steps η_j and the options. The schedules' pieces
/// are its methods: the dual model ([`StepContext::sensitivity`]), the DualNewton multiplier
/// step ([`StepContext::newton_update`]), the paper's ([`StepContext::paper_update`]) and the
/// feasibility test.
struct StepContext<'a> {
    n: usize,
    m: usize,
    alpha: &'a [f64],
    inv_diag: Vec<f64>,
    eta: Vec<f64>,
    opts: &'a StepOptions,
}

/// The dual model at one evaluation ([`StepContext::sensitivity`]): the rows' D^½-norms,
/// S = G H⁻¹ Gᵀ (row-major m × m), and the shortfall each dual step should close.
type Sensitivity = (Vec<f64>, Vec<f64>, Vec<f64>);

impl<'a> StepContext<'a> {
    fn new(sigma0: &[f64], alpha: &'a [f64], opts: &'a StepOptions) -> Self {
        let n = sigma0.len();
        // D = (∇²KL at the prior)⁻¹ = diag(σ⁰², ½).
        let inv_diag: Vec<f64> = sigma0
            .iter()
            .map(|s| s * s)
            .chain(std::iter::repeat_n(0.5, n))
            .collect();
        let eta: Vec<f64> = alpha
            .iter()
            .map(|a| {
                if opts.eta_per_allowance {
                    opts.eta * (1.0 - crate::optimize::ALPHA) / (1.0 - a).max(1e-12)
                } else {
                    opts.eta
                }
            })
            .collect();
        Self {
            n,
            m: alpha.len(),
            alpha,
            inv_diag,
            eta,
            opts,
        }
    }

    /// A fresh L-BFGS memory (preconditioned by D when the options say so).
    fn fresh_memory(&self) -> LbfgsMemory {
        if self.opts.precondition {
            LbfgsMemory::preconditioned(self.inv_diag.clone())
        } else {
            LbfgsMemory::default()
        }
    }

    /// Every F_j ≥ α_j − `feasibility_tol`.
    fn feasible(&self, p: &[f64]) -> bool {
        p.iter()
            .zip(self.alpha)
            .all(|(p, a)| *p >= a - self.opts.feasibility_tol)
    }

    /// The rows g_j (θ-gradients), their D^½-norms, and S = G H⁻¹ Gᵀ at the evaluation `eval`
    /// (H⁻¹ from `memory`, D when it holds no pair or is `None`).
    fn sensitivity(&self, eval: &Evaluation, memory: Option<&LbfgsMemory>) -> Sensitivity {
        let (m, n) = (self.m, self.n);

        let mut g = vec![0.0; m * 2 * n];
        // The shortfall each dual step should close: on the probit scale, or F₀·(ln α − ln F)
        // for a term in its log form (the row is then F₀·∇ln F).
        let mut targets = vec![0.0; m];
        for j in 0..m {
            let (_, log) = term_row(
                eval,
                j,
                n,
                self.alpha[j],
                &mut g[j * 2 * n..(j + 1) * 2 * n],
            );
            let p = eval.probabilities[j];
            targets[j] = if log {
                let lp = if eval.log_probabilities.is_empty() {
                    p.ln()
                } else {
                    eval.log_probabilities[j]
                };
                LOG_FORM_BELOW * (self.alpha[j].ln() - lp)
            } else {
                probit_residual(self.alpha[j], p)
            };
        }
        let norms: Vec<f64> = (0..m)
            .map(|j| {
                g[j * 2 * n..(j + 1) * 2 * n]
                    .iter()
                    .zip(&self.inv_diag)
                    .map(|(gi, hi)| gi * gi * hi)
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let mut hg = vec![0.0; m * 2 * n];
        for j in (0..m).filter(|&j| norms[j] > NO_GRADIENT) {
            let (row, out) = (
                &g[j * 2 * n..(j + 1) * 2 * n],
                &mut hg[j * 2 * n..(j + 1) * 2 * n],
            );
            match memory {
                Some(mem) if !mem.is_empty() => mem.apply_inverse(row, out),
                _ => out
                    .iter_mut()
                    .zip(row.iter().zip(&self.inv_diag))
                    .for_each(|(o, (r, h))| *o = r * h),
            }
        }
        let mut s = vec![0.0; m * m];
        for i in (0..m).filter(|&i| norms[i] > NO_GRADIENT) {
            for j in (0..m).filter(|&j| norms[j] > NO_GRADIENT) {
                let gi = &g[i * 2 * n..(i + 1) * 2 * n];
                let hj = &hg[j * 2 * n..(j + 1) * 2 * n];
                s[i * m + j] = gi.iter().zip(hj).map(|(a, b)| a * b).sum();
            }
        }
        // Symmetrise (the L-BFGS model is symmetric up to rounding).
        for i in 0..m {
            for j in 0..i {
                let v = 0.5 * (s[i * m + j] + s[j * m + i]);
                s[i * m + j] = v;
                s[j * m + i] = v;
            }
        }
        (norms, s, targets)
    }

    /// The next multipliers of the DualNewton schedule (module header, step 3; the trust
    /// limits when `limit`), and whether a violated constraint has no gradient.
    fn newton_update(
        &self,
        lambda: &[f64],
        probs: &[f64],
        norms: &[f64],
        s: &[f64],
        target: &[f64],
        limit: bool,
    ) -> (Vec<f64>, bool) {
        let m = self.m;

        let residual: Vec<f64> = self.alpha.iter().zip(probs).map(|(a, p)| a - p).collect();
        let free: Vec<bool> = norms.iter().map(|g| *g > NO_GRADIENT).collect();
        let mut next = dual_newton_target(s, target, lambda, &free, self.opts.lambda_floor);
        let mut stuck = false;
        for j in 0..m {
            if free[j] {
                // A decrease that moves ∇_θ L by more than `settle_tol` (it changes θ) is
                // limited; one that does not (a constraint that no longer acts) is not.
                let moves = (lambda[j] - next[j]) * norms[j] > self.opts.settle_tol;
                if limit && moves {
                    next[j] = next[j].max(lambda[j] / self.opts.max_ratio);
                }
                if limit {
                    next[j] = next[j].min((lambda[j] * self.opts.max_ratio).max(self.opts.lambda0));
                }
            } else if residual[j] > self.opts.feasibility_tol {
                stuck = true;
                next[j] = lambda[j] * (self.eta[j] * residual[j]).exp();
            } else {
                next[j] = self.opts.lambda_floor;
            }
        }
        (next, stuck)
    }

    /// The paper's multiplier update λ_j ← λ_j · exp(η_j (α_j − F_j)).
    fn paper_update(&self, lambda: &[f64], probs: &[f64]) -> Vec<f64> {
        lambda
            .iter()
            .zip(self.alpha.iter().zip(probs).zip(&self.eta))
            .map(|(l, ((a, p), e))| l * (e * (a - p)).exp())
            .collect()
    }
}

/// Runs Optimisation 1 at one step with the schedule of `opts` (module header): rounds of L-BFGS on
/// L(·, λ) followed by λ_j ← λ_j · exp(η_j (α_j − F_j(θ))), until the stopping test holds, a
/// constraint proves hopeless, or the rounds or evaluations run out. Always returns (bounded work,
/// never panics on well-sized input).
///
/// # Panics
/// When the slice lengths disagree with the constraint set (the caller validates them).
pub fn optimize_step(
    step: usize,
    set: &dyn ConstraintSet,
    mu0: &[f64],
    sigma0: &[f64],
    alpha: &[f64],
    opts: &StepOptions,
) -> StepReport {
    let n = set.n_dofs();
    let m = set.n_constraints();
    let newton = opts.schedule == Schedule::DualNewton;
    let mut theta: Vec<f64> = mu0
        .iter()
        .copied()
        .chain(sigma0.iter().map(|s| s.ln()))
        .collect();
    let ctx = StepContext::new(sigma0, alpha, opts);
    let mut lag = Lagrangian::new(set, mu0, sigma0, alpha, &vec![opts.lambda0; m]);
    let mut memory = ctx.fresh_memory();
    let theta0 = theta.clone();
    let (initial, initial_start) = lag.with_evaluation(&theta, |e| {
        let p = e.probabilities.clone();
        let start = (newton && opts.lambda0_from_prior).then(|| ctx.sensitivity(e, None));
        (p, start)
    });
    let mut probs = initial.clone();
    let prior_estimate = initial_start.is_some();
    let prior_has_gradient: Vec<bool> = initial_start
        .as_ref()
        .map_or(vec![true; m], |(norms, _, _)| {
            norms.iter().map(|g| *g > NO_GRADIENT).collect()
        });
    let mut rounds_taken_back = 0;
    if let Some((norms, s, targets)) = initial_start {
        let zero = vec![opts.lambda_floor; m];
        let (l0, _) = ctx.newton_update(&zero, &probs, &norms, &s, &targets, false);
        lag.set_lambda(&l0);
    }
    // The last round that met every constraint (θ, its probabilities, its L-BFGS memory, and
    // its λ): a DualNewton step that throws the solution far out of feasibility from there is
    // taken back and halved in log λ.
    let mut last_feasible: Option<FeasibleRound> = None;
    let mut taken_back: Option<Vec<f64>> = None;
    let mut inner_iterations = 0;
    let mut status = StepStatus::MaxIters;
    let mut outer = 0;
    let mut kl_prev = 0.0;
    let mut numerical_failure = initial.iter().any(|p| !p.is_finite());
    let mut stop_infeasible = false;
    while !numerical_failure && outer < opts.max_outer {
        let left = opts.max_evaluations.saturating_sub(lag.evaluations());
        if left == 0 {
            break;
        }
        outer += 1;
        let inner_opts = LbfgsOptions {
            // A strong-Wolfe search takes at least one evaluation per iteration.
            max_iters: opts.lbfgs.max_iters.min(left),
            ..opts.lbfgs.clone()
        };
        let res = match opts.inner_solver {
            InnerSolver::Own => lbfgs::minimize_warm(&lag, &theta, &inner_opts, &mut memory),
            InnerSolver::Argmin => lbfgs::minimize_argmin(&lag, &theta, &inner_opts),
        };
        inner_iterations += res.iterations;
        taken_back = None;
        if !(res.value.is_finite() && res.x.iter().all(|v| v.is_finite())) {
            if res.status == LbfgsStatus::LineSearchFailed && outer == 1 {
                numerical_failure = true;
            }
            break;
        }
        let moved = theta
            .iter()
            .zip(&res.x)
            .fold(0.0f64, |acc, (a, b)| acc.max((a - b).abs()));
        theta = res.x;
        let lambda = lag.lambda().to_vec();
        let next = if newton {
            let mem = (opts.inner_solver == InnerSolver::Own).then_some(&memory);
            let (norms, s, targets, p) = lag.with_evaluation(&theta, |e| {
                let (norms, s, targets) = ctx.sensitivity(e, mem);
                (norms, s, targets, e.probabilities.clone())
            });
            probs = p;
            let violation = alpha
                .iter()
                .zip(&probs)
                .fold(0.0f64, |v, (a, p)| v.max((a - p) / (1.0 - a)));
            // The start estimate is a linearisation at the prior; when the first round left a
            // constraint that was violated there with more than half its shortfall, start over
            // from the prior with the paper's λ⁰.
            if outer == 1 && prior_estimate {
                let poor = (0..m).any(|j| {
                    let r0 = alpha[j] - initial[j];
                    prior_has_gradient[j]
                        && r0 > opts.feasibility_tol
                        && alpha[j] - probs[j] > 0.5 * r0
                });
                if poor {
                    rounds_taken_back += 1;
                    theta.clone_from(&theta0);
                    probs.clone_from(&initial);
                    memory = ctx.fresh_memory();
                    lag.set_lambda(&vec![opts.lambda0; m]);
                    continue;
                }
            }
            if violation > opts.backtrack_violation {
                if let Some(FeasibleRound {
                    theta: theta_f,
                    probs: probs_f,
                    memory: memory_f,
                    lambda: lambda_f,
                }) = &last_feasible
                {
                    // Back to the feasible round, half the step in log λ.
                    let half: Vec<f64> = lambda_f
                        .iter()
                        .zip(&lambda)
                        .map(|(a, b)| (a * b).sqrt())
                        .collect();
                    theta.clone_from(theta_f);
                    probs.clone_from(probs_f);
                    memory = memory_f.clone();
                    lag.set_lambda(&half);
                    taken_back = Some(lambda_f.clone());
                    rounds_taken_back += 1;
                    continue;
                }
            }
            if ctx.feasible(&probs) {
                last_feasible = Some(FeasibleRound {
                    theta: theta.clone(),
                    probs: probs.clone(),
                    memory: memory.clone(),
                    lambda: lambda.clone(),
                });
            }
            let (next, stuck) = ctx.newton_update(&lambda, &probs, &norms, &s, &targets, true);
            let settle: f64 = (0..m).map(|j| (next[j] - lambda[j]).abs() * norms[j]).sum();
            let inner_done = res.status != LbfgsStatus::MaxIters;
            if ctx.feasible(&probs) && inner_done && settle <= opts.settle_tol {
                status = StepStatus::Converged;
                break;
            }
            if stuck {
                stop_infeasible = true;
                break;
            }
            next
        } else {
            probs = lag.with_evaluation(&theta, |e| e.probabilities.clone());
            let kl_now = lag.kl(&theta);
            let settled =
                moved <= opts.theta_tol || (kl_now - kl_prev).abs() <= opts.kl_rel_tol * kl_now;
            kl_prev = kl_now;
            if ctx.feasible(&probs) && settled && outer > 1 {
                status = StepStatus::Converged;
                break;
            }
            ctx.paper_update(&lambda, &probs)
        };
        if next.iter().any(|l| *l > opts.lambda_max) || outer == opts.max_outer {
            // The report keeps the multipliers of the last inner solve.
            if next.iter().any(|l| *l > opts.lambda_max) {
                stop_infeasible = !ctx.feasible(&probs);
            }
            break;
        }
        lag.set_lambda(&next);
    }
    if numerical_failure {
        status = StepStatus::NumericalFailure;
    } else if status != StepStatus::Converged {
        status = if ctx.feasible(&probs) && !stop_infeasible {
            StepStatus::MaxIters
        } else {
            StepStatus::Infeasible
        };
    }
    // After a step taken back, θ is that of the feasible round, and so are its multipliers.
    let lambda = taken_back.unwrap_or_else(|| lag.lambda().to_vec());
    let sigma: Vec<f64> = theta[n..].iter().map(|s| s.exp()).collect();
    let kl = lag.kl(&theta);
    let duality_gap = lambda
        .iter()
        .zip(probs.iter().zip(alpha))
        .map(|(l, (p, a))| l * (p - a))
        .sum();
    StepReport {
        step,
        status,
        duality_gap,
        outer_iterations: outer,
        rounds_taken_back,
        inner_iterations,
        evaluations: lag.evaluations(),
        labels: (0..m).map(|j| set.label(j)).collect(),
        alpha: alpha.to_vec(),
        initial_probabilities: initial,
        probabilities: probs,
        lambda,
        kl,
        mu: theta[..n].to_vec(),
        sigma,
    }
}
