//! argmin 0.11's L-BFGS (More–Thuente line search) behind the same [`Objective`] and
//! [`LbfgsResult`] as this crate's own minimiser ([`minimize_argmin`], [`super::super::InnerSolver::Argmin`]).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | f, ∇f | `ArgminProblem` | the objective, its last evaluation cached |

use super::*;

/// Adapter that lets argmin 0.11's solvers call an [`Objective`]: argmin asks for the value and
/// the gradient separately, so the last evaluation is cached to avoid computing both twice.
struct ArgminProblem<'a> {
    f: &'a dyn Objective,
    cache: RefCell<(Vec<f64>, f64, Vec<f64>)>,
    evaluations: &'a RefCell<usize>,
    best: &'a RefCell<(f64, Vec<f64>)>,
}

impl ArgminProblem<'_> {
    fn eval(&self, x: &[f64]) -> (f64, Vec<f64>) {
        {
            let c = self.cache.borrow();
            if c.0.as_slice() == x {
                return (c.1, c.2.clone());
            }
        }
        let mut g = vec![0.0; self.f.dim()];
        let v = self.f.value_and_gradient(x, &mut g);
        *self.evaluations.borrow_mut() += 1;
        let v = if v.is_finite() { v } else { f64::INFINITY };
        {
            let mut b = self.best.borrow_mut();
            if v < b.0 {
                *b = (v, x.to_vec());
            }
        }
        *self.cache.borrow_mut() = (x.to_vec(), v, g.clone());
        (v, g)
    }
}

impl argmin::core::CostFunction for ArgminProblem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.eval(x).0)
    }
}

impl argmin::core::Gradient for ArgminProblem<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, x: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        Ok(self.eval(x).1)
    }
}

/// Minimises `f` from `x0` with argmin 0.11's `LBFGS` (More–Thuente line search, `Vec<f64>`
/// back end), under the same budgets as [`minimize`]. An argmin error (a failed line search)
/// becomes `LineSearchFailed` with the best point evaluated so far.
pub fn minimize_argmin(f: &dyn Objective, x0: &[f64], opts: &LbfgsOptions) -> LbfgsResult {
    use argmin::core::{Executor, State, TerminationReason, TerminationStatus};
    use argmin::solver::linesearch::MoreThuenteLineSearch;
    use argmin::solver::quasinewton::LBFGS;
    let evaluations = RefCell::new(0usize);
    let best = RefCell::new((f64::INFINITY, x0.to_vec()));
    let problem = ArgminProblem {
        f,
        cache: RefCell::new((Vec::new(), f64::INFINITY, Vec::new())),
        evaluations: &evaluations,
        best: &best,
    };
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), opts.memory.max(1))
        .with_tolerance_grad(opts.grad_tol)
        .and_then(|s| s.with_tolerance_cost(opts.cost_tol));
    let Ok(solver) = solver else {
        return LbfgsResult {
            x: x0.to_vec(),
            value: f64::INFINITY,
            iterations: 0,
            evaluations: 0,
            status: LbfgsStatus::LineSearchFailed,
        };
    };
    let run = Executor::new(problem, solver)
        .configure(|state| state.param(x0.to_vec()).max_iters(opts.max_iters as u64))
        .timer(false)
        .run();
    let (iterations, status) = match &run {
        Ok(res) => {
            let state = res.state();
            let status = match state.get_termination_status() {
                TerminationStatus::Terminated(TerminationReason::MaxItersReached) => {
                    LbfgsStatus::MaxIters
                }
                TerminationStatus::Terminated(
                    TerminationReason::SolverConverged | TerminationReason::TargetCostReached,
                ) => LbfgsStatus::Converged,
                _ => LbfgsStatus::LineSearchFailed,
            };
            (state.get_iter() as usize, status)
        }
        // argmin reports a failed line search as an error; the best point evaluated is kept.
        Err(_) => (opts.max_iters, LbfgsStatus::LineSearchFailed),
    };
    drop(run);
    let (value, x) = best.into_inner();
    LbfgsResult {
        x,
        value,
        iterations,
        evaluations: evaluations.into_inner(),
        status,
    }
}
