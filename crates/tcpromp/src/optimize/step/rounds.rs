//! The round loop of [`super::optimize_step`] in argmin's init / next-iteration shape:
//! [`Rounds::init`] (θ⁰, the evaluation at the prior, the start multipliers),
//! [`Rounds::next_iteration`] (the inner solve, then the schedule's round), each stopping rule a
//! named method, and each way out an [`End`] that [`Rounds::report`] maps to the step's status.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | θ⁰ | `Start::theta` | (μ⁰, log σ⁰): where the step starts, and restarts after a poor start estimate |
//! | θ, λ | `Rounds::theta`, `Rounds::lag` | the current point and multipliers |
//! | H | `Rounds::memory` | the L-BFGS memory kept between rounds |

use super::lagrangian::Cache;
use super::solve::{DualBuffers, FeasibleRound, NO_GRADIENT, StepContext};
use super::*;

/// Why the rounds of one step ended; [`Rounds::report`] turns it into the [`StepStatus`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum End {
    /// The schedule's stopping test held.
    Converged,
    /// The objective was not finite at the prior, or the first inner solve failed there.
    NumericalFailure,
    /// A violated constraint has no gradient (no local move raises it).
    NoGradient,
    /// A multiplier passed `lambda_max`.
    MultiplierBound,
    /// The rounds or the evaluations ran out, or an inner solve left the finite domain.
    Budget,
}

/// What one round ([`Rounds::next_iteration`]) decided.
pub(super) enum Round {
    /// Go on with the multipliers the round computed ([`Rounds::take_next_lambda`]).
    Next,
    /// The round was discarded and the state reset (a poor start estimate, a step taken back);
    /// go on with the multipliers the reset set.
    Retry,
    /// Stop.
    Stop(End),
}

/// Where one step's optimisation started: θ⁰, F at the prior, and (DualNewton start estimate)
/// which constraints had a gradient there.
#[derive(Default)]
struct Start {
    theta: Vec<f64>,
    probs: Vec<f64>,
    /// The multipliers came from the dual Newton step at the prior (`lambda0_from_prior`).
    estimated: bool,
    has_gradient: Vec<bool>,
}

/// The buffers of one step's optimisation, kept from step to step (one per thread in
/// [`optimize_step`]; [`super::optimize_step_in`] takes one from the caller). Reusing one changes
/// no result: every buffer is resized and overwritten before it is read.
#[derive(Default)]
pub struct StepWorkspace {
    cache: Cache,
    lambda: Vec<f64>,
    inv_diag: Vec<f64>,
    eta: Vec<f64>,
    probit_alpha: Vec<f64>,
    start: Start,
    theta: Vec<f64>,
    probs: Vec<f64>,
    memory: LbfgsMemory,
    feasible: FeasibleRound,
    taken_back: Vec<f64>,
    prev_lambda: Vec<f64>,
    dual: DualBuffers,
    lbfgs: LbfgsWorkspace,
}

impl StepWorkspace {
    /// An empty workspace (its buffers grow to the first problem's sizes).
    pub fn new() -> Self {
        Self::default()
    }
}

/// The state of one step's Optimisation 1 between rounds, in argmin's init / next-iteration
/// shape ([`Rounds::init`], [`Rounds::next_iteration`]); each schedule piece and stopping rule is
/// a named method.
pub(super) struct Rounds<'a> {
    ctx: StepContext<'a>,
    pub(super) lag: Lagrangian<'a>,
    start: Start,
    theta: Vec<f64>,
    probs: Vec<f64>,
    memory: LbfgsMemory,
    /// The last round that met every constraint (when `has_feasible`): a DualNewton step that
    /// throws the solution far out of feasibility from there is taken back and halved in log λ.
    feasible: FeasibleRound,
    has_feasible: bool,
    /// After a step taken back (when `is_taken_back`): the multipliers of the feasible round θ
    /// returned to.
    taken_back: Vec<f64>,
    is_taken_back: bool,
    /// The multipliers of the current round's inner solve.
    prev_lambda: Vec<f64>,
    /// The dual model and the next multipliers.
    dual: DualBuffers,
    /// The inner L-BFGS's scratch; its `x` is the inner solve's result.
    lbfgs: LbfgsWorkspace,
    outer: usize,
    inner_iterations: usize,
    rounds_taken_back: usize,
    /// [`Schedule::Paper`]: the KL after the previous round.
    kl_prev: f64,
    /// Evaluations the current round's inner solve used.
    round_evaluations: usize,
}

impl<'a> Rounds<'a> {
    /// θ⁰ = (μ⁰, log σ⁰), one evaluation at the prior, and the start multipliers: the dual Newton
    /// step from λ = 0 (DualNewton with `lambda0_from_prior`), else `lambda0` on every constraint.
    pub(super) fn init(
        set: &'a dyn ConstraintSet,
        mu0: &'a [f64],
        sigma0: &'a [f64],
        alpha: &'a [f64],
        opts: &'a StepOptions,
        ws: &mut StepWorkspace,
    ) -> Self {
        let m = set.n_constraints();
        let newton = opts.schedule == Schedule::DualNewton;
        let mut theta = std::mem::take(&mut ws.theta);
        theta.clear();
        theta.extend(mu0.iter().copied().chain(sigma0.iter().map(|s| s.ln())));
        let ctx = StepContext::new(
            sigma0,
            alpha,
            opts,
            (
                std::mem::take(&mut ws.inv_diag),
                std::mem::take(&mut ws.eta),
                std::mem::take(&mut ws.probit_alpha),
            ),
        );
        let mut lambda = std::mem::take(&mut ws.lambda);
        lambda.clear();
        lambda.resize(m, opts.lambda0);
        let mut lag = Lagrangian::in_parts(
            set,
            mu0,
            sigma0,
            alpha,
            lambda,
            std::mem::take(&mut ws.cache),
        );
        let mut memory = std::mem::take(&mut ws.memory);
        ctx.reset_memory(&mut memory);
        let mut start = std::mem::take(&mut ws.start);
        let mut dual = std::mem::take(&mut ws.dual);
        let estimated = newton && opts.lambda0_from_prior;
        lag.with_evaluation(&theta, |e| {
            start.probs.clear();
            start.probs.extend_from_slice(&e.probabilities);
            if estimated {
                ctx.sensitivity(e, None, &mut dual);
            }
        });
        start.has_gradient.clear();
        if estimated {
            start
                .has_gradient
                .extend(dual.norms.iter().map(|g| *g > NO_GRADIENT));
        } else {
            start.has_gradient.resize(m, true);
        }
        start.estimated = estimated;
        let mut prev_lambda = std::mem::take(&mut ws.prev_lambda);
        if estimated {
            prev_lambda.clear();
            prev_lambda.resize(m, opts.lambda_floor);
            ctx.newton_update(&prev_lambda, &start.probs, &mut dual, false);
            lag.set_lambda(&dual.next);
        }
        start.theta.clone_from(&theta);
        let mut probs = std::mem::take(&mut ws.probs);
        probs.clone_from(&start.probs);
        Self {
            ctx,
            lag,
            start,
            theta,
            probs,
            memory,
            feasible: std::mem::take(&mut ws.feasible),
            has_feasible: false,
            taken_back: std::mem::take(&mut ws.taken_back),
            is_taken_back: false,
            prev_lambda,
            dual,
            lbfgs: std::mem::take(&mut ws.lbfgs),
            outer: 0,
            inner_iterations: 0,
            rounds_taken_back: 0,
            kl_prev: 0.0,
            round_evaluations: 0,
        }
    }

    /// Sets the multipliers the last round computed ([`Round::Next`]).
    pub(super) fn take_next_lambda(&mut self) {
        self.lag.set_lambda(&self.dual.next);
    }

    /// Stopping rule before a round: the prior's evaluation is not finite
    /// ([`End::NumericalFailure`]), or the rounds or the evaluations ran out ([`End::Budget`]).
    pub(super) fn before_round(&self) -> Option<End> {
        if self.outer == 0 && self.start.probs.iter().any(|p| !p.is_finite()) {
            return Some(End::NumericalFailure);
        }
        (self.outer >= self.ctx.opts.max_outer || self.evaluations_left() == 0)
            .then_some(End::Budget)
    }

    fn evaluations_left(&self) -> usize {
        self.ctx
            .opts
            .max_evaluations
            .saturating_sub(self.lag.evaluations())
    }

    /// One round: the inner solve of L(·, λ), then the schedule's multiplier step and its
    /// stopping rules.
    pub(super) fn next_iteration(&mut self) -> Round {
        self.outer += 1;
        let before = self.lag.evaluations();
        let res = self.inner_solve();
        self.round_evaluations = self.lag.evaluations() - before;
        self.inner_iterations += res.iterations;
        self.is_taken_back = false;
        let x = self.lbfgs.x();
        if !(res.value.is_finite() && x.iter().all(|v| v.is_finite())) {
            let failed_at_prior = res.status == LbfgsStatus::LineSearchFailed && self.outer == 1;
            return Round::Stop(if failed_at_prior {
                End::NumericalFailure
            } else {
                End::Budget
            });
        }
        let moved = self
            .theta
            .iter()
            .zip(x)
            .fold(0.0f64, |acc, (a, b)| acc.max((a - b).abs()));
        self.theta.copy_from_slice(x);
        let mut lambda = std::mem::take(&mut self.prev_lambda);
        lambda.clear();
        lambda.extend_from_slice(self.lag.lambda());
        let inner_done = res.status != LbfgsStatus::MaxIters;
        let round = match self.ctx.opts.schedule {
            Schedule::DualNewton => self.dual_newton_round(&lambda, inner_done),
            Schedule::Paper => self.paper_round(&lambda, moved),
        };
        self.prev_lambda = lambda;
        match round {
            Ok(()) => self.after_update(),
            Err(round) => round,
        }
    }

    /// L-BFGS on L(·, λ) from θ, its iterations cut to the evaluations left (a strong-Wolfe
    /// search takes at least one evaluation per iteration); the point found is `self.lbfgs.x()`.
    fn inner_solve(&mut self) -> lbfgs::LbfgsSummary {
        let opts = self.ctx.opts;
        let inner_opts = LbfgsOptions {
            max_iters: opts.lbfgs.max_iters.min(self.evaluations_left()),
            ..opts.lbfgs.clone()
        };
        match opts.inner_solver {
            InnerSolver::Own => lbfgs::minimize_warm_in(
                &self.lag,
                &self.theta,
                &inner_opts,
                &mut self.memory,
                opts.line_search_evaluations,
                &mut self.lbfgs,
            ),
            InnerSolver::Argmin => {
                let res = lbfgs::minimize_argmin(&self.lag, &self.theta, &inner_opts);
                self.lbfgs = LbfgsWorkspace::with_x(res.x);
                lbfgs::LbfgsSummary {
                    value: res.value,
                    iterations: res.iterations,
                    evaluations: res.evaluations,
                    status: res.status,
                }
            }
        }
    }

    /// The DualNewton schedule after an inner solve: the dual model at θ, then (in this order)
    /// the poor-start restart, the take-back, the record of a feasible round, the multiplier
    /// step (into `dual.next`) and its stopping rules. `Err` is a round that ends here.
    fn dual_newton_round(
        &mut self,
        lambda: &[f64],
        inner_done: bool,
    ) -> std::result::Result<(), Round> {
        let ctx = &self.ctx;
        let mem = (ctx.opts.inner_solver == InnerSolver::Own).then_some(&self.memory);
        let (dual, probs) = (&mut self.dual, &mut self.probs);
        self.lag.with_evaluation(&self.theta, |e| {
            ctx.sensitivity(e, mem, dual);
            probs.clear();
            probs.extend_from_slice(&e.probabilities);
        });
        if self.poor_start_estimate() {
            self.restart_from_prior();
            return Err(Round::Retry);
        }
        if self.runaway() && self.take_back(lambda) {
            return Err(Round::Retry);
        }
        if self.ctx.feasible(&self.probs) {
            let f = &mut self.feasible;
            f.theta.clone_from(&self.theta);
            f.probs.clone_from(&self.probs);
            f.memory.copy_from(&self.memory);
            f.lambda.clear();
            f.lambda.extend_from_slice(lambda);
            self.has_feasible = true;
        }
        let stuck = self
            .ctx
            .newton_update(lambda, &self.probs, &mut self.dual, true);
        if self.dual_settled(lambda, inner_done) {
            return Err(Round::Stop(End::Converged));
        }
        if stuck {
            return Err(Round::Stop(End::NoGradient));
        }
        if self.budget_short() {
            return Err(Round::Stop(End::Budget));
        }
        Ok(())
    }

    /// Stopping rule (DualNewton, `budget_lookahead`): this round met every constraint and fewer
    /// evaluations are left than it used.
    fn budget_short(&self) -> bool {
        self.ctx.opts.budget_lookahead
            && self.ctx.feasible(&self.probs)
            && self.evaluations_left() < self.round_evaluations
    }

    /// Stopping rule (DualNewton start): the start estimate is a linearisation at the prior;
    /// it was poor when the first round left a constraint that was violated there (and had a
    /// gradient) with more than half its shortfall.
    fn poor_start_estimate(&self) -> bool {
        if self.outer != 1 || !self.start.estimated {
            return false;
        }
        let (alpha, tol) = (self.ctx.alpha, self.ctx.opts.feasibility_tol);
        (0..self.ctx.m).any(|j| {
            let r0 = alpha[j] - self.start.probs[j];
            self.start.has_gradient[j] && r0 > tol && alpha[j] - self.probs[j] > 0.5 * r0
        })
    }

    /// Starts over from the prior with the paper's λ⁰ on every constraint.
    fn restart_from_prior(&mut self) {
        self.rounds_taken_back += 1;
        self.theta.clone_from(&self.start.theta);
        self.probs.clone_from(&self.start.probs);
        self.ctx.reset_memory(&mut self.memory);
        self.lag.fill_lambda(self.ctx.opts.lambda0);
    }

    /// Some F_j short by more than `backtrack_violation` · (1 − α_j).
    fn runaway(&self) -> bool {
        let violation = self
            .ctx
            .alpha
            .iter()
            .zip(&self.probs)
            .fold(0.0f64, |v, (a, p)| v.max((a - p) / (1.0 - a)));
        violation > self.ctx.opts.backtrack_violation
    }

    /// Back to the last feasible round, half the step in log λ (false when there is none).
    fn take_back(&mut self, lambda: &[f64]) -> bool {
        if !self.has_feasible {
            return false;
        }
        let feasible = &self.feasible;
        self.lag
            .lambda_mut()
            .iter_mut()
            .zip(feasible.lambda.iter().zip(lambda))
            .for_each(|(h, (a, b))| *h = (a * b).sqrt());
        self.theta.clone_from(&feasible.theta);
        self.probs.clone_from(&feasible.probs);
        self.memory.copy_from(&feasible.memory);
        self.taken_back.clone_from(&feasible.lambda);
        self.is_taken_back = true;
        self.rounds_taken_back += 1;
        true
    }

    /// Stopping rule (DualNewton): the inner solve converged, every constraint is met, and the
    /// multiplier step would no longer move θ (Σ_j |λ'_j − λ_j| ‖D^½ g_j‖₂ ≤ `settle_tol`).
    fn dual_settled(&self, lambda: &[f64], inner_done: bool) -> bool {
        let (next, norms) = (&self.dual.next, &self.dual.norms);
        let settle: f64 = (0..self.ctx.m)
            .map(|j| (next[j] - lambda[j]).abs() * norms[j])
            .sum();
        self.ctx.feasible(&self.probs) && inner_done && settle <= self.ctx.opts.settle_tol
    }

    /// The paper's schedule after an inner solve: its stopping rule (every constraint met and θ
    /// settled, after the first round), else the update λ_j · exp(η_j (α_j − F_j)).
    fn paper_round(&mut self, lambda: &[f64], moved: f64) -> std::result::Result<(), Round> {
        let probs = &mut self.probs;
        self.lag.with_evaluation(&self.theta, |e| {
            probs.clear();
            probs.extend_from_slice(&e.probabilities);
        });
        let opts = self.ctx.opts;
        let kl_now = self.lag.kl(&self.theta);
        let settled =
            moved <= opts.theta_tol || (kl_now - self.kl_prev).abs() <= opts.kl_rel_tol * kl_now;
        self.kl_prev = kl_now;
        if self.ctx.feasible(&self.probs) && settled && self.outer > 1 {
            return Err(Round::Stop(End::Converged));
        }
        self.ctx
            .paper_update(lambda, &self.probs, &mut self.dual.next);
        Ok(())
    }

    /// Stopping rules after a multiplier step: a multiplier past `lambda_max`, or the last
    /// round (the report keeps the multipliers of the last inner solve).
    fn after_update(&self) -> Round {
        if self.dual.next.iter().any(|l| *l > self.ctx.opts.lambda_max) {
            Round::Stop(End::MultiplierBound)
        } else if self.outer == self.ctx.opts.max_outer {
            Round::Stop(End::Budget)
        } else {
            Round::Next
        }
    }

    /// The step's report for the rounds' `end`; the buffers go back to `ws`.
    pub(super) fn report(
        self,
        step: usize,
        set: &dyn ConstraintSet,
        end: End,
        ws: &mut StepWorkspace,
    ) -> StepReport {
        let feasible = self.ctx.feasible(&self.probs);
        let status = match end {
            End::Converged => StepStatus::Converged,
            End::NumericalFailure => StepStatus::NumericalFailure,
            End::NoGradient => StepStatus::Infeasible,
            End::MultiplierBound | End::Budget if feasible => StepStatus::MaxIters,
            End::MultiplierBound | End::Budget => StepStatus::Infeasible,
        };
        let (n, m, alpha) = (self.ctx.n, self.ctx.m, self.ctx.alpha);
        // After a step taken back, θ is that of the feasible round, and so are its multipliers.
        let lambda = if self.is_taken_back {
            self.taken_back.clone()
        } else {
            self.lag.lambda().to_vec()
        };
        let theta = &self.theta;
        let sigma: Vec<f64> = theta[n..].iter().map(|s| s.exp()).collect();
        let kl = self.lag.kl(theta);
        let duality_gap = lambda
            .iter()
            .zip(self.probs.iter().zip(alpha))
            .map(|(l, (p, a))| l * (p - a))
            .sum();
        let report = StepReport {
            step,
            status,
            duality_gap,
            outer_iterations: self.outer,
            rounds_taken_back: self.rounds_taken_back,
            inner_iterations: self.inner_iterations,
            evaluations: self.lag.evaluations(),
            labels: (0..m).map(|j| set.label(j)).collect(),
            alpha: alpha.to_vec(),
            initial_probabilities: self.start.probs.clone(),
            probabilities: self.probs.clone(),
            lambda,
            kl,
            mu: theta[..n].to_vec(),
            sigma,
        };
        (ws.inv_diag, ws.eta, ws.probit_alpha) = self.ctx.into_buffers();
        (ws.lambda, ws.cache) = self.lag.into_parts();
        ws.start = self.start;
        ws.theta = self.theta;
        ws.probs = self.probs;
        ws.memory = self.memory;
        ws.feasible = self.feasible;
        ws.taken_back = self.taken_back;
        ws.prev_lambda = self.prev_lambda;
        ws.dual = self.dual;
        ws.lbfgs = self.lbfgs;
        report
    }
}
