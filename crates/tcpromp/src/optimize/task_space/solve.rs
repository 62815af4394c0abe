//! Algorithm 1 on a task-space problem: the re-detection passes over the steps' constraint
//! sets and the weight-space refit.

use super::*;

impl TaskSpaceProblem {
    /// Runs Algorithm 1: Optimisation 1 on the feature steps (those where some F_j < α_j at the
    /// initial marginals), every other step keeping its initial marginals, then the refit.
    ///
    /// With `redetect_rounds` = N > 0, Algorithm 1 is applied again to its own result, at most N
    /// times: the refitted ProMP becomes the initial one, its feature steps (some F_j below
    /// α_j − `feasibility_tol` at the refitted marginals) are optimised with the KL to the
    /// refitted marginals, and the refit starts from the refitted weights. It stops early when no
    /// step violates, so that "only the steps that violate are optimised" holds for the final
    /// distribution. (Re-optimising a newly violating step from its *initial* marginals would
    /// change nothing: those marginals meet the constraints, so they are that step's optimum.)
    /// The constraints themselves (ranges from the first prior) do not change between passes.
    ///
    /// # Errors
    /// Only for inconsistent input (already validated by [`TaskSpaceProblem::new`]).
    pub fn solve_ours(&self, opts: &Algorithm1Options) -> Result<OursSolution> {
        let start = std::time::Instant::now();
        let initial = self.marginals_of(&self.w_mean, &self.w_cov)?;
        let mut passes = TaskPasses {
            problem: self,
            sides: self.obstacle_sides(),
            no_range: vec![false; self.n_steps()],
            sets: Vec::new(),
            noise: vec![0.0; self.n_dims()],
        };
        let out = run_passes(
            &mut passes,
            (self.w_mean.clone(), self.w_cov.clone()),
            initial,
            opts,
            &PassOptions {
                rounds: self.redetect_rounds,
                overrelaxation: self.redetect_overrelaxation,
            },
        )?;
        let no_range = passes.no_range;
        let (reports, per_pass, stop, fit) = (out.reports, out.steps_per_pass, out.stop, out.refit);
        let time_optimization1_s = out.time_optimization1_s;
        let time_s = start.elapsed().as_secs_f64();
        let mut feature_steps: Vec<usize> = reports.iter().map(|r| r.step).collect();
        feature_steps.sort_unstable();
        feature_steps.dedup();
        Ok(OursSolution {
            range_dropped_steps: (0..self.n_steps()).filter(|&t| no_range[t]).collect(),
            parameters: ParameterCount::new(self.n_dims(), self.n_basis(), reports.len()),
            feature_steps,
            reports,
            steps_per_pass: per_pass,
            stop,
            refit: fit,
            time_optimization1_s,
            time_s,
        })
    }
}

/// The task-space problem as seen by the re-detection passes: Tangent normals taken at each
/// pass's initial means, and the range retry of [`TaskSpaceProblem::solve_ours`].
struct TaskPasses<'a> {
    problem: &'a TaskSpaceProblem,
    sides: Vec<Vec<f64>>,
    /// Steps whose range constraints were dropped (kept from then on).
    no_range: Vec<bool>,
    sets: Vec<(TaskSpaceSet, Vec<f64>)>,
    noise: Vec<f64>,
}

impl PassProblem for TaskPasses<'_> {
    type Model = (DVector<f64>, DMatrix<f64>);

    fn n_steps(&self) -> usize {
        self.problem.n_steps()
    }

    fn begin_pass(&mut self, initial: &Marginals) {
        self.sets = self
            .problem
            .step_sets_without_ranges(initial, &self.sides, &self.no_range);
    }

    fn set(&self, t: usize) -> (&dyn ConstraintSet, &[f64]) {
        (&self.sets[t].0, &self.sets[t].1)
    }

    /// Safety first: a step that cannot meet its range constraints together with the obstacles
    /// (the range μ⁰ ± 2σ⁰ of a prior conditioned on a nearby via-point can be narrower than the
    /// way around an obstacle) is optimised again without them, and keeps that result when it
    /// meets the rest; from then on the step has no range constraint, and the result says so
    /// (`range_dropped_steps`, not all feasible).
    fn revise(&mut self, initial: &Marginals, new: &mut [StepReport], opts: &Algorithm1Options) {
        if !self.problem.range_constraints {
            return;
        }
        let retry: Vec<usize> = new
            .iter()
            .enumerate()
            .filter(|(_, r)| r.status == StepStatus::Infeasible && !self.no_range[r.step])
            .map(|(i, _)| i)
            .collect();
        if retry.is_empty() {
            return;
        }
        let mut flags = self.no_range.clone();
        retry.iter().for_each(|&i| flags[new[i].step] = true);
        let loose = self
            .problem
            .step_sets_without_ranges(initial, &self.sides, &flags);
        for i in retry {
            let t = new[i].step;
            let r = optimize_step(
                t,
                &loose[t].0,
                &initial.mu_at(t),
                &initial.sigma_at(t),
                &loose[t].1,
                &opts.step,
            );
            if matches!(r.status, StepStatus::Converged | StepStatus::MaxIters) {
                self.no_range[t] = true;
                new[i] = r;
            }
        }
    }

    fn refit(
        &self,
        model: &Self::Model,
        targets: &Marginals,
    ) -> Result<(Self::Model, RefitResult)> {
        let fit = refit(
            &RefitProblem {
                basis: &self.problem.basis,
                w_mean0: &model.0,
                w_cov0: &model.1,
                noise_var: &self.noise,
                targets,
            },
            &self.problem.refit,
        )?;
        Ok(((fit.w_mean.clone(), fit.w_cov.clone()), fit))
    }

    fn marginals(&self, model: &Self::Model) -> Option<Marginals> {
        // A refitted covariance without a Cholesky factor cannot start another pass.
        model.1.clone().cholesky()?;
        self.problem.marginals_of(&model.0, &model.1).ok()
    }
}

/// What Algorithm 1 produced on a task-space problem.
#[derive(Debug, Clone)]
pub struct OursSolution {
    /// Steps optimised in some pass, ascending.
    pub feature_steps: Vec<usize>,
    /// The per-step reports of every pass, pass by pass (a step optimised in two passes has two).
    pub reports: Vec<StepReport>,
    /// Number of steps optimised in each pass (length 1 without re-detection).
    pub steps_per_pass: Vec<usize>,
    /// Why the passes ended.
    pub stop: PassStop,
    /// Steps optimised without their range constraints, which could not be met together with
    /// the obstacles there (see [`TaskSpaceProblem::solve_ours`]).
    pub range_dropped_steps: Vec<usize>,
    /// The last refit: μ_w*, Σ_w* and its residuals.
    pub refit: RefitResult,
    /// Parameter counts.
    pub parameters: ParameterCount,
    /// Wall-clock time of Optimisation 1 alone (the per-step loops).
    pub time_optimization1_s: f64,
    /// Wall-clock time of Optimisations 1 and 2.
    pub time_s: f64,
}
