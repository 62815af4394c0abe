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
//!
//! The round loop's state and its stopping rules are in `rounds.rs` (`Rounds`).

use super::lagrangian::term_row;
use super::rounds::{Round, Rounds};
use super::*;

/// A DualNewton round that met every constraint, kept to take back a later step (its buffers
/// are reused from round to round and step to step).
#[derive(Default)]
pub(super) struct FeasibleRound {
    pub(super) theta: Vec<f64>,
    pub(super) probs: Vec<f64>,
    pub(super) memory: LbfgsMemory,
    pub(super) lambda: Vec<f64>,
}

/// The dual model at one evaluation ([`StepContext::sensitivity`]) and the multiplier step
/// computed from it ([`StepContext::newton_update`], [`StepContext::paper_update`]), in buffers
/// reused from round to round and step to step.
#[derive(Default)]
pub(super) struct DualBuffers {
    /// The rows g_j, row-major m × 2n.
    g: Vec<f64>,
    /// H⁻¹ g_j, row-major m × 2n.
    hg: Vec<f64>,
    /// S = G H⁻¹ Gᵀ, row-major m × m.
    pub(super) s: Vec<f64>,
    /// ‖D^½ g_j‖₂.
    pub(super) norms: Vec<f64>,
    /// The shortfall each dual step should close.
    pub(super) targets: Vec<f64>,
    /// α_j − F_j.
    residual: Vec<f64>,
    /// The constraints with a gradient.
    free: Vec<bool>,
    /// The dual step λ' − λ.
    delta: Vec<f64>,
    /// The next multipliers.
    pub(super) next: Vec<f64>,
}

/// `v` resized to `len` and filled with `value`.
fn fill<T: Copy>(v: &mut Vec<T>, len: usize, value: T) {
    v.clear();
    v.resize(len, value);
}

/// Below this ‖D^½ g_j‖₂ a constraint has no gradient: its multiplier does not move θ.
pub(super) const NO_GRADIENT: f64 = 1e-9;
/// Sweeps of projected Gauss–Seidel on the dual model.
const QP_SWEEPS: usize = 200;

/// The shortfall α − F linearised on the probit scale: φ(z)·(Φ⁻¹(α) − z), z = Φ⁻¹(F). A step
/// ΔF = φ(z)·Δz that closes it makes z, not F, move linearly, which matches how tail
/// probabilities respond (F = Φ(z) with z ≈ linear in θ for a Gaussian margin). Falls back to
/// α − F where Φ⁻¹ is not finite.
fn probit_residual(alpha: f64, probit_alpha: f64, p: f64) -> f64 {
    if p > 1e-300 && p < 1.0 - 1e-15 {
        let z = probit(p);
        let r = normal_pdf(z) * (probit_alpha - z);
        if r.is_finite() {
            return r;
        }
    }
    alpha - p
}

/// Φ⁻¹(q).
fn probit(q: f64) -> f64 {
    -std::f64::consts::SQRT_2 * erfc_inv(2.0 * q)
}

/// The dual Newton target λ' ≥ `floor` that maximises (α − F)ᵀΔ − ½ ΔᵀSΔ, Δ = λ' − λ, over the
/// constraints in `free` (others keep λ), written into `next`. `s` is row-major `m × m`; `delta`
/// is scratch.
fn dual_newton_target(
    s: &[f64],
    residual: &[f64],
    lambda: &[f64],
    free: &[bool],
    floor: f64,
    delta: &mut Vec<f64>,
    next: &mut Vec<f64>,
) {
    let m = lambda.len();
    let max_diag = (0..m)
        .filter(|&j| free[j])
        .fold(0.0f64, |acc, j| acc.max(s[j * m + j]));
    let ridge = 1e-10 * max_diag;
    fill(delta, m, 0.0);
    for _ in 0..QP_SWEEPS {
        let mut change = 0.0f64;
        for j in (0..m).filter(|&j| free[j]) {
            let row = &s[j * m..(j + 1) * m];
            let sd: f64 = row.iter().zip(delta.iter()).map(|(a, d)| a * d).sum();
            let d_jj = s[j * m + j] + ridge;
            let new = (delta[j] + (residual[j] - sd) / d_jj).max(floor - lambda[j]);
            change = change.max((new - delta[j]).abs() / (lambda[j] + new).abs().max(floor));
            delta[j] = new;
        }
        if change <= 1e-12 {
            break;
        }
    }
    next.clear();
    next.extend(lambda.iter().zip(delta.iter()).map(|(l, d)| l + d));
}

/// The fixed data of one step's optimisation ([`optimize_step`]): sizes, α, D (the inverse KL
/// Hessian at the prior), the per-constraint steps η_j and the options. The schedules' pieces
/// are its methods: the dual model ([`StepContext::sensitivity`]), the DualNewton multiplier
/// step ([`StepContext::newton_update`]), the paper's ([`StepContext::paper_update`]) and the
/// feasibility test.
pub(super) struct StepContext<'a> {
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) alpha: &'a [f64],
    inv_diag: Vec<f64>,
    eta: Vec<f64>,
    /// Φ⁻¹(α_j).
    probit_alpha: Vec<f64>,
    pub(super) opts: &'a StepOptions,
}

impl<'a> StepContext<'a> {
    /// The context of one step; `inv_diag`, `eta` and `probit_alpha` are buffers (contents
    /// discarded).
    pub(super) fn new(
        sigma0: &[f64],
        alpha: &'a [f64],
        opts: &'a StepOptions,
        (mut inv_diag, mut eta, mut probit_alpha): (Vec<f64>, Vec<f64>, Vec<f64>),
    ) -> Self {
        let n = sigma0.len();
        // D = (∇²KL at the prior)⁻¹ = diag(σ⁰², ½).
        inv_diag.clear();
        inv_diag.extend(
            sigma0
                .iter()
                .map(|s| s * s)
                .chain(std::iter::repeat_n(0.5, n)),
        );
        eta.clear();
        eta.extend(alpha.iter().map(|a| {
            if opts.eta_per_allowance {
                opts.eta * (1.0 - crate::optimize::ALPHA) / (1.0 - a).max(1e-12)
            } else {
                opts.eta
            }
        }));
        probit_alpha.clear();
        probit_alpha.extend(alpha.iter().map(|&a| probit(a)));
        Self {
            n,
            m: alpha.len(),
            alpha,
            inv_diag,
            eta,
            probit_alpha,
            opts,
        }
    }

    /// The buffers back ([`StepContext::new`]).
    pub(super) fn into_buffers(self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        (self.inv_diag, self.eta, self.probit_alpha)
    }

    /// Empties `memory` into a fresh L-BFGS memory (preconditioned by D when the options say
    /// so).
    pub(super) fn reset_memory(&self, memory: &mut LbfgsMemory) {
        memory.reset(self.opts.precondition.then_some(self.inv_diag.as_slice()));
    }

    /// Every F_j ≥ α_j − `feasibility_tol`.
    pub(super) fn feasible(&self, p: &[f64]) -> bool {
        p.iter()
            .zip(self.alpha)
            .all(|(p, a)| *p >= a - self.opts.feasibility_tol)
    }

    /// The rows g_j (θ-gradients), their D^½-norms, and S = G H⁻¹ Gᵀ at the evaluation `eval`
    /// (H⁻¹ from `memory`, D when it holds no pair or is `None`), into `d` (`g`, `norms`, `s`,
    /// `targets`).
    pub(super) fn sensitivity(
        &self,
        eval: &Evaluation,
        memory: Option<&LbfgsMemory>,
        d: &mut DualBuffers,
    ) {
        let (m, n) = (self.m, self.n);

        let g = &mut d.g;
        fill(g, m * 2 * n, 0.0);
        // The shortfall each dual step should close: on the probit scale, or F₀·(ln α − ln F)
        // for a term in its log form (the row is then F₀·∇ln F).
        let targets = &mut d.targets;
        fill(targets, m, 0.0);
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
                probit_residual(self.alpha[j], self.probit_alpha[j], p)
            };
        }
        let norms = &mut d.norms;
        norms.clear();
        norms.extend((0..m).map(|j| {
            g[j * 2 * n..(j + 1) * 2 * n]
                .iter()
                .zip(&self.inv_diag)
                .map(|(gi, hi)| gi * gi * hi)
                .sum::<f64>()
                .sqrt()
        }));
        let hg = &mut d.hg;
        fill(hg, m * 2 * n, 0.0);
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
        let s = &mut d.s;
        fill(s, m * m, 0.0);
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
    }

    /// The next multipliers of the DualNewton schedule (module header, step 3; the trust
    /// limits when `limit`) from the dual model in `d` (`norms`, `s`, `targets`), into
    /// `d.next`; true when a violated constraint has no gradient.
    pub(super) fn newton_update(
        &self,
        lambda: &[f64],
        probs: &[f64],
        d: &mut DualBuffers,
        limit: bool,
    ) -> bool {
        let m = self.m;
        let residual = &mut d.residual;
        residual.clear();
        residual.extend(self.alpha.iter().zip(probs).map(|(a, p)| a - p));
        let free = &mut d.free;
        free.clear();
        free.extend(d.norms.iter().map(|g| *g > NO_GRADIENT));
        let next = &mut d.next;
        dual_newton_target(
            &d.s,
            &d.targets,
            lambda,
            free,
            self.opts.lambda_floor,
            &mut d.delta,
            next,
        );
        let norms = &d.norms;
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
        stuck
    }

    /// The paper's multiplier update λ_j ← λ_j · exp(η_j (α_j − F_j)), into `next`.
    pub(super) fn paper_update(&self, lambda: &[f64], probs: &[f64], next: &mut Vec<f64>) {
        next.clear();
        next.extend(
            lambda
                .iter()
                .zip(self.alpha.iter().zip(probs).zip(&self.eta))
                .map(|(l, ((a, p), e))| l * (e * (a - p)).exp()),
        );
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
    let problem = StepProblem {
        step,
        set,
        mu0,
        sigma0,
        alpha,
    };
    WORKSPACE.with(|ws| match ws.try_borrow_mut() {
        Ok(mut ws) => optimize_step_in(problem, opts, &mut ws),
        // Only a constraint set that optimises a step inside its own evaluation gets here.
        Err(_) => optimize_step_in(problem, opts, &mut StepWorkspace::default()),
    })
}

thread_local! {
    /// The workspace of [`optimize_step`]: one per thread (per rayon worker).
    static WORKSPACE: RefCell<StepWorkspace> = RefCell::new(StepWorkspace::default());
}

/// One step's problem, the arguments of [`optimize_step`] before its options.
#[derive(Clone, Copy)]
pub struct StepProblem<'a> {
    /// The step's index (reported back).
    pub step: usize,
    /// Its constraint set.
    pub set: &'a dyn ConstraintSet,
    /// The prior marginal means μ⁰, one per dof.
    pub mu0: &'a [f64],
    /// The prior marginal standard deviations σ⁰.
    pub sigma0: &'a [f64],
    /// The constraints' probability bounds α_j.
    pub alpha: &'a [f64],
}

/// [`optimize_step`] in the caller's workspace `ws`: the same result, bit for bit, whatever `ws`
/// held before (its buffers are reused, their contents never read). Once `ws` has reached the
/// sizes of a problem (dofs, constraints, L-BFGS pairs), the rounds do not allocate; only the
/// report's vectors are new.
///
/// # Panics
/// As [`optimize_step`].
pub fn optimize_step_in(
    problem: StepProblem<'_>,
    opts: &StepOptions,
    ws: &mut StepWorkspace,
) -> StepReport {
    let StepProblem {
        step,
        set,
        mu0,
        sigma0,
        alpha,
    } = problem;
    let mut rounds = Rounds::init(set, mu0, sigma0, alpha, opts, ws);
    let end = loop {
        if let Some(end) = rounds.before_round() {
            break end;
        }
        match rounds.next_iteration() {
            Round::Next => rounds.take_next_lambda(),
            Round::Retry => {}
            Round::Stop(end) => break end,
        }
    };
    rounds.report(step, set, end, ws)
}
