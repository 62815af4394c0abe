//! Task-space problems: ProMPs whose dimensions are Cartesian coordinates (identity kinematics),
//! the setting of the 2-D obstacle-avoidance experiments of the paper's ref. \[22\] (Frank et al.
//! 2021). Both Algorithm 1 and the ref. \[22\] baseline solve the same [`TaskSpaceProblem`], so
//! they can be held against each other on that paper's own ground.
//!
//! File format (JSON; weights dimension-major, all basis weights of dimension 0 first):
//! `{"n_dims":2,"basis":[[..n_basis]..n_steps rows],"w_mean":[..],"w_cov":[[..]..],
//!   "repellers":[{"center":[x,y],"radius":r}],"walls":[{"normal":[..],"offset":b}],
//!   "waypoints":[{"step":t,"point":[..],"tolerance":d}],"violation_probability_max":1e-3}`
//! (`walls`, `waypoints` optional; an optional `"name"`). Walls allow `normal·x ≤ offset`.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | Ψ | `basis` | `n_steps × n_basis`, shared by every dimension |
//! | μ_w, Σ_w | `w_mean`, `w_cov` | weight distribution, dimension-major |
//! | x_t = Ψ_t w | trajectory point | identity kinematics: the task point itself |
//! | α_rep = 1 − p_max | repeller confidence | from `violation_probability_max` |
//! | α = 0.95 | wall and waypoint confidence | the paper's α |
//!
//! What the moment matching does on these problems (measured on `problems/`, see its README):
//! the paper's corner set {μ_k ± 2σ_k} of a 2-D point is four points that never include the
//! mean. Far from an obstacle it overstates the clearance's variance about 4×, so with
//! α_rep = 0.999 nearly every step becomes a feature step (corner F = 0.994 at 3 m from the
//! obstacle, where the exact probability of entering it is 3·10⁻⁶); near one it is blind, and
//! Optimisation 1 finds the blind spots: a mean at the obstacle's centre with the four corners
//! symmetric about it gives V ≈ 0 and F = 1 while 97 % of the step's mass lies inside. The 2D+1
//! sigma points ([`TaskMoments::AxisPoints`]) contain the mean and close that hole.

pub mod constraints;
mod file;
mod report;
mod sides;
mod solve;
pub use solve::STALL_PATIENCE;

pub use file::{MAX_MAGNITUDE, ProblemFile, RepellerSpec, WallSpec, WaypointSpec};
pub use report::{MonteCarlo, TaskSpaceReport};
pub use sides::{SQUEEZE_SIGMA_RATIO, SideChoice, SideCost, SideScoring};
pub use solve::OursSolution;

/// Default bound on re-detection passes ([`TaskSpaceProblem::redetect_rounds`]); the passes stop
/// as soon as no step violates, which on `problems/` takes 6–40 passes ([`super::passes`]).
pub use super::passes::DEFAULT_REDETECT_ROUNDS;
pub use super::passes::PassStop;

/// Default [`TaskSpaceProblem::target_margins`]: c = 8 in the first pass, 3 in the later ones.
/// Measured on the 36 instances of `problems/` and its generated seed 1, (first, later): (0, 0)
/// 439 passes in all, ours' KL 0.78 of ref. \[22\]'s on average; (0, 2) 280, 0.81; (0, 4) 229,
/// 0.85; (2, 2) 274, 0.80; (8, 2) 267, 0.78; (3, 3) 246, 0.81; (8, 3) 235, 0.80 — every union
/// and KL target met in each. A first-pass margin lowers the KL (it leaves less for the later
/// passes to correct); a later-pass margin saves passes at some KL.
pub const DEFAULT_TARGET_MARGINS: (f64, f64) = (8.0, 3.0);

/// Default [`TaskSpaceProblem::reach_extrapolation_max`]. With the target margins, on
/// `problems/` and its generated seed 1 (36 instances): 1 (off) 235 passes in all, 1.25 198,
/// 1.5 161, 1.75 147, 2 143; ours' KL against ref. \[22\]'s (max, mean) 1.80 / 0.80 up to 1.5,
/// then 2.12 / 0.83 at 1.75 and 2.83 / 0.85 at 2 (one instance over the KL target each). On
/// seed 2 with the six shipped (unseen when it was chosen) 1.5 took 198 passes against 280, the
/// KL unchanged.
pub const DEFAULT_REACH_EXTRAPOLATION_MAX: f64 = 1.5;

/// Default [`TaskSpaceProblem::step_tolerances`]: each step's inner L-BFGS stops at
/// ‖∇L‖∞ ≤ 10⁻⁴ · max(1, |L|) (the step options' default 10⁻⁶) and its multipliers count as
/// settled at Σ_j |Δλ_j| ‖D^½ g_j‖₂ ≤ 10⁻³ (default 10⁻⁴). The target margins already aim each
/// step c · slack past its α_j, and the refit moves every step afterwards, so solving a step's
/// Lagrangian to 10⁻⁶ bought nothing. Measured (session 9, `tcpromp optimize --problem F
/// --samples 20000`, step evaluations of the passes): six shipped problems 32 430 → 23 961,
/// seed 1's 30 100 784 → 74 111 (passes 143 → 148), seed 2's 30 115 430 → 85 004 (180 → 181);
/// every union and KL target met, KLs equal to 2 digits, no step report `Infeasible`.
/// Looser is cheaper but not safe: (10⁻³, 10⁻³) saved 38 % but left 28 later-pass steps of seed
/// 1 `Infeasible` (1.4·10⁻⁴ short of their α_j' after 30 rounds of a few evaluations each), so
/// 13 of its 30 results no longer estimated themselves feasible; 3·10⁻³ changed the side choice
/// of `gen_s1_25` (KL 15.6 against 2 × 6.7).
pub const DEFAULT_STEP_TOLERANCES: (f64, f64) = (1e-4, 1e-3);

/// The refit settings of task-space problems: β = 1 (the block fit's KL to the prior weighs as
/// much as the squared log-σ residuals) and the precision-weighted mean fit with γ = 10
/// ([`RefitOptions::mean_prior_weight`]). With 101 steps over 10 basis functions per dimension
/// the robot's settings (β = 10⁻⁴, minimum-change mean) follow every per-step target and pay for
/// it with weight-space KLs of 20–200 on `problems/`; with these, 1.5–14 (see `problems/README.md`).
pub fn task_space_refit() -> RefitOptions {
    RefitOptions {
        kl_weight: 1.0,
        mean_prior_weight: 10.0,
        above_weight: 1.0,
        ..RefitOptions::default()
    }
}

pub use constraints::{TaskConstraint, TaskMoments, TaskSpaceSet};

use super::passes::{PassOptions, PassProblem, run_passes};
use super::refit::{ParameterCount, RefitOptions, RefitProblem, RefitResult, refit};
use super::verify::{self, ConstraintKind, KindRates, Verification, VerifyOptions};
use super::{
    ALPHA, Algorithm1Options, Marginals, StepReport, StepStatus, optimize_step, passes, step,
};
use crate::constraints::{ConstraintSet, Evaluation};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A validated task-space problem.
#[derive(Debug, Clone)]
pub struct TaskSpaceProblem {
    /// The file's content.
    pub file: ProblemFile,
    /// Ψ, `n_steps × n_basis`.
    pub basis: DMatrix<f64>,
    /// μ_w⁰.
    pub w_mean: DVector<f64>,
    /// Σ_w⁰.
    pub w_cov: DMatrix<f64>,
    /// The moment-matching point set of Algorithm 1's constraints (default: the paper's corners).
    pub moment_set: TaskMoments,
    /// Keep each dimension within the prior's μ⁰_t ± 2σ⁰_t at every step with probability α,
    /// the joint-range constraint that Algorithm 1 always carries (paper §2.2.2 (1): "retaining
    /// the original joint ranges"; with identity kinematics the dimensions are the dofs).
    /// Default true; both methods get it.
    pub range_constraints: bool,
    /// Further passes of Algorithm 1 on its own refitted result (0: the paper's single pass).
    /// The refit changes the marginals of every step, so steps can violate their constraints in
    /// the refitted ProMP; each pass re-detects the feature steps there, optimises them and
    /// refits. Stops early when no step violates. See [`TaskSpaceProblem::solve_ours`].
    pub redetect_rounds: usize,
    /// Settings of Algorithm 1's refit (Optimisation 2); see [`task_space_refit`] for the
    /// task-space defaults.
    pub refit: RefitOptions,
    /// ω of the re-detection passes (after the first): a re-optimised step's refit target is
    /// its pass-initial marginal moved ω times the way to its optimum (μ linearly, σ in log
    /// scale). The refit reaches only about half of a single step's change (its neighbours keep
    /// their marginals and the fit is tied to the prior), so with ω = 1 the passes close the
    /// remaining shortfall geometrically (6–60 passes on `problems/`); ω = 2 (the default)
    /// needs 2–11, at 3–11 % more KL and a lower union violation. 1 in the paper's reading.
    pub redetect_overrelaxation: f64,
    /// The target margins c of the first and of the later passes: a pass's Optimisation 1 aims
    /// at α_j' = min(α_j + c · slack_j, (1 + α_j)/2) (slack_j the later passes' detection
    /// allowance, [`super::passes::redetect_slack`]: 10⁻⁴ for the repellers at α = 0.999,
    /// 5·10⁻⁴ at α = 0.95) while the detection keeps α_j. The refit reaches only part of a
    /// step's change, so a step optimised to α_j exactly lands a little short and is optimised
    /// again, by less each pass (the passes' tail: 4–8 steps a pass for 10 passes on
    /// `problems/obstacle_wall_waypoints.json`). The step reports' `alpha` are these α_j'; the
    /// detection, the reports' own figures and the sampling verification use α_j. Default
    /// [`DEFAULT_TARGET_MARGINS`]; (0, 0) in the paper's reading.
    pub target_margins: (f64, f64),
    /// Per-step extrapolation of the later passes' refit targets, at most this factor: a step
    /// optimised again whose previous refit reached only the share r of its target change
    /// (measured at its marginal: μ in units of σ, σ in log scale) gets its target moved
    /// min(max(1/(r ω), 1), this) times as far as ω alone would. The refit reaches some steps
    /// (the waypoints' ends, the ranges at a bend) far less than the half that ω = 2 assumes,
    /// and those steps made the passes' tail. Default [`DEFAULT_REACH_EXTRAPOLATION_MAX`];
    /// 1 (off) in the paper's reading.
    pub reach_extrapolation_max: f64,
    /// The inner gradient tolerance and the multiplier settle tolerance of each step's
    /// Optimisation 1 on this problem, (`lbfgs.grad_tol`, `settle_tol`), replacing those of the
    /// caller's [`super::StepOptions`] ([`TaskSpaceProblem::step_options`]); `None` keeps the
    /// caller's. Default [`DEFAULT_STEP_TOLERANCES`]; `None` in the paper's reading.
    pub step_tolerances: Option<(f64, f64)>,
    /// Choose the sides of interacting obstacles by the cost of Optimisation 1
    /// ([`TaskSpaceProblem::chosen_sides`]) instead of taking each from the prior's mean path
    /// alone ([`TaskSpaceProblem::obstacle_sides`]). Default true; false in the paper's reading.
    pub choose_sides: bool,
}

impl TaskSpaceProblem {
    /// The paper's reading of Algorithm 1, read literally: the corner set, one pass, the refit
    /// with the robot's defaults (minimum-change mean fit, β = 10⁻⁴) but symmetric residuals
    /// (w₊ = 1). On obstacle problems it fails (module header); kept for comparison.
    pub fn use_paper_reading(&mut self) {
        self.moment_set = TaskMoments::Corners;
        self.redetect_rounds = 0;
        self.refit = RefitOptions {
            above_weight: 1.0,
            ..RefitOptions::default()
        };
        self.redetect_overrelaxation = 1.0;
        self.target_margins = (0.0, 0.0);
        self.reach_extrapolation_max = 1.0;
        self.choose_sides = false;
        self.step_tolerances = None;
    }

    /// The options Algorithm 1 runs with on this problem: `opts` with
    /// [`TaskSpaceProblem::step_tolerances`] in its step options.
    pub fn step_options(&self, opts: &Algorithm1Options) -> Algorithm1Options {
        let mut o = opts.clone();
        if let Some((grad_tol, settle_tol)) = self.step_tolerances {
            o.step.lbfgs.grad_tol = grad_tol;
            o.step.settle_tol = settle_tol;
        }
        o
    }

    /// Number of task dimensions.
    pub fn n_dims(&self) -> usize {
        self.file.n_dims
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.basis.nrows()
    }

    /// Number of basis functions per dimension.
    pub fn n_basis(&self) -> usize {
        self.basis.ncols()
    }

    /// Per-step marginals of a weight distribution: μ_{t,k} = Ψ_t w_k, σ_{t,k}² = Ψ_t Σ_kk Ψ_tᵀ.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when some marginal variance is not positive.
    pub fn marginals_of(&self, w_mean: &DVector<f64>, w_cov: &DMatrix<f64>) -> Result<Marginals> {
        Self::marginals_from(&self.basis, self.n_dims(), w_mean, w_cov)
    }

    fn marginals_from(
        basis: &DMatrix<f64>,
        n: usize,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
    ) -> Result<Marginals> {
        let (t_n, k_b) = basis.shape();
        let mut mu = DMatrix::zeros(t_n, n);
        let mut sigma = DMatrix::zeros(t_n, n);
        for k in 0..n {
            let block = w_cov.view((k * k_b, k * k_b), (k_b, k_b));
            let m = basis * w_mean.rows(k * k_b, k_b);
            let bs = basis * block;
            for t in 0..t_n {
                mu[(t, k)] = m[t];
                sigma[(t, k)] = bs.row(t).dot(&basis.row(t)).max(0.0).sqrt();
            }
        }
        Marginals::new(mu, sigma)
    }

    /// Confidence of each constraint kind: repellers 1 − `violation_probability_max`, walls and
    /// waypoints the paper's α = 0.95.
    pub fn repeller_alpha(&self) -> f64 {
        1.0 - self.file.violation_probability_max
    }

    /// The prior's range μ⁰_{t,k} ± 2σ⁰_{t,k} of every step and dimension, as (lo, hi).
    pub fn prior_ranges(&self) -> Vec<Vec<(f64, f64)>> {
        let m = self
            .marginals_of(&self.w_mean, &self.w_cov)
            .expect("the prior was validated positive definite");
        (0..self.n_steps())
            .map(|t| {
                (0..self.n_dims())
                    .map(|k| {
                        let (mu, sd) = (m.mu[(t, k)], m.sigma[(t, k)]);
                        (mu - 2.0 * sd, mu + 2.0 * sd)
                    })
                    .collect()
            })
            .collect()
    }

    /// The constraint set of every step (ranges, repellers and walls everywhere, waypoints at
    /// their step) and the α of each of its constraints, at the prior's marginals (see
    /// [`TaskSpaceProblem::step_sets_at`]).
    pub fn step_sets(&self) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        let m = self
            .marginals_of(&self.w_mean, &self.w_cov)
            .expect("the prior was validated positive definite");
        self.step_sets_at(&m, &self.obstacle_sides())
    }

    /// The side of each obstacle, chosen once from the prior's mean path (a unit vector from the
    /// centre): at the step t* whose prior mean is nearest the centre, the component of
    /// μ⁰_t* − c perpendicular to the path's direction there; when the path runs through the
    /// centre (that component below 10⁻⁹ of the radius), the direction rotated +90° in the plane
    /// of the first two dimensions (in 1-D: the sign of μ⁰_t* − c). All steps near an obstacle
    /// pass it on this side ([`TaskMoments::Tangent`]), so the refit can follow them; Algorithm 1
    /// revises the sides of obstacles that squeeze the path ([`TaskSpaceProblem::chosen_sides`]).
    pub fn obstacle_sides(&self) -> Vec<Vec<f64>> {
        let m = self
            .marginals_of(&self.w_mean, &self.w_cov)
            .expect("the prior was validated positive definite");
        let (t_n, n) = (self.n_steps(), self.n_dims());
        self.file
            .repellers
            .iter()
            .map(|r| {
                let dist2 = |t: usize| -> f64 {
                    (0..n).map(|k| (m.mu[(t, k)] - r.center[k]).powi(2)).sum()
                };
                let t_star = (0..t_n)
                    .min_by(|&a, &b| dist2(a).total_cmp(&dist2(b)))
                    .unwrap_or(0);
                let (ta, tb) = (t_star.saturating_sub(1), (t_star + 1).min(t_n - 1));
                let mut u: Vec<f64> = (0..n).map(|k| m.mu[(tb, k)] - m.mu[(ta, k)]).collect();
                let un = u.iter().map(|a| a * a).sum::<f64>().sqrt();
                if un > 0.0 {
                    u.iter_mut().for_each(|a| *a /= un);
                }
                let v: Vec<f64> = (0..n).map(|k| m.mu[(t_star, k)] - r.center[k]).collect();
                let along: f64 = v.iter().zip(&u).map(|(a, b)| a * b).sum();
                let mut side: Vec<f64> = v.iter().zip(&u).map(|(a, b)| a - along * b).collect();
                let norm = side.iter().map(|a| a * a).sum::<f64>().sqrt();
                if norm > 1e-9 * r.radius {
                    side.iter_mut().for_each(|a| *a /= norm);
                } else if n >= 2 && un > 0.0 {
                    side = vec![0.0; n];
                    side[0] = -u[1];
                    side[1] = u[0];
                    let norm = side.iter().map(|a| a * a).sum::<f64>().sqrt();
                    if norm > 0.0 {
                        side.iter_mut().for_each(|a| *a /= norm);
                    } else {
                        side = vec![0.0; n];
                        side[1] = 1.0;
                    }
                } else {
                    side = vec![0.0; n];
                    side[0] = if v[0] < 0.0 { -1.0 } else { 1.0 };
                }
                side
            })
            .collect()
    }

    /// The constraint set of every step with the α of each constraint; with
    /// [`TaskMoments::Tangent`] each repeller's tangent normal is taken at the step's mean in
    /// `at` ([`constraints::side_normal`] with the obstacle's `sides` entry).
    pub fn step_sets_at(
        &self,
        at: &Marginals,
        sides: &[Vec<f64>],
    ) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        self.step_sets_without_ranges(at, sides, &vec![false; self.n_steps()])
    }

    /// As [`TaskSpaceProblem::step_sets_at`], without the range constraints at the steps where
    /// `no_range[t]`.
    pub fn step_sets_without_ranges(
        &self,
        at: &Marginals,
        sides: &[Vec<f64>],
        no_range: &[bool],
    ) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        self.step_sets_with_ranges(at, sides, no_range, &self.prior_ranges())
    }

    /// As [`TaskSpaceProblem::step_sets_without_ranges`] with the prior's ranges given
    /// ([`TaskSpaceProblem::prior_ranges`], computed once by the passes).
    pub(crate) fn step_sets_with_ranges(
        &self,
        at: &Marginals,
        sides: &[Vec<f64>],
        no_range: &[bool],
        ranges: &[Vec<(f64, f64)>],
    ) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        (0..self.n_steps())
            .map(|t| self.step_set(t, at, sides, no_range[t], &ranges[t]))
            .collect()
    }

    /// Step `t`'s set of [`TaskSpaceProblem::step_sets_with_ranges`] (`ranges_t` its prior
    /// ranges, left out when `no_range`) and the α of each constraint.
    pub(crate) fn step_set(
        &self,
        t: usize,
        at: &Marginals,
        sides: &[Vec<f64>],
        no_range: bool,
        ranges_t: &[(f64, f64)],
    ) -> (TaskSpaceSet, Vec<f64>) {
        let (set, alpha) = self.step_template(t, no_range, ranges_t);
        (self.with_normals(set, t, at, sides), alpha)
    }

    /// Step `t`'s set without its tangent normals (the part that depends on neither the
    /// marginals nor the sides) and the α of each constraint: ranges (unless `no_range`),
    /// repellers, walls, the waypoints of step `t`.
    pub(crate) fn step_template(
        &self,
        t: usize,
        no_range: bool,
        ranges_t: &[(f64, f64)],
    ) -> (TaskSpaceSet, Vec<f64>) {
        let mut cs = Vec::new();
        let mut labels = Vec::new();
        let mut alpha = Vec::new();
        let mut add = |c: TaskConstraint, label: String, a: f64| {
            cs.push(c);
            labels.push(label);
            alpha.push(a);
        };
        if self.range_constraints && !no_range {
            for (k, &(lo, hi)) in ranges_t.iter().enumerate() {
                let c = TaskConstraint::Range { dim: k, lo, hi };
                add(c, format!("range x{k}"), ALPHA);
            }
        }
        for (i, r) in self.file.repellers.iter().enumerate() {
            let c = TaskConstraint::Repeller {
                center: r.center.clone(),
                radius: r.radius,
            };
            add(c, format!("repeller {i}"), self.repeller_alpha());
        }
        for (i, w) in self.file.walls.iter().enumerate() {
            let c = TaskConstraint::Wall {
                normal: w.normal.clone(),
                offset: w.offset,
            };
            add(c, format!("wall {i}"), ALPHA);
        }
        for (i, w) in self.file.waypoints.iter().enumerate() {
            if w.step == t {
                let c = TaskConstraint::Waypoint {
                    point: w.point.clone(),
                    tolerance: w.tolerance,
                };
                add(c, format!("waypoint {i}"), ALPHA);
            }
        }
        let set = TaskSpaceSet::new(self.n_dims(), cs, labels).with_moment_set(self.moment_set);
        (set, alpha)
    }

    /// `set` (step `t`'s [`TaskSpaceProblem::step_template`]) with [`TaskMoments::Tangent`]'s
    /// normals: repeller i's [`constraints::side_normal`] at step `t`'s mean in `at` with
    /// `sides[i]`. Other estimates need none.
    pub(crate) fn with_normals(
        &self,
        set: TaskSpaceSet,
        t: usize,
        at: &Marginals,
        sides: &[Vec<f64>],
    ) -> TaskSpaceSet {
        if self.moment_set != TaskMoments::Tangent {
            return set;
        }
        let mu = at.mu_at(t);
        let mut i = 0;
        let tangents = set
            .constraints()
            .iter()
            .map(|c| match c {
                TaskConstraint::Repeller { center, radius } => {
                    i += 1;
                    Some(constraints::side_normal(
                        &mu,
                        center,
                        *radius,
                        &sides[i - 1],
                    ))
                }
                _ => None,
            })
            .collect();
        set.with_tangents(tangents)
    }

    /// Monte-Carlo check of a weight distribution: shares of `n_samples` trajectories (seeded)
    /// that enter an obstacle at any step, cross a wall at any step, miss a waypoint; the
    /// sampler of [`super::verify`] (any `n_samples` ≥ 1, no verdict).
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] when `w_cov` has a clearly negative eigenvalue,
    /// [`Error::InvalidInput`] for 0 samples.
    pub fn monte_carlo(
        &self,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
        n_samples: usize,
        seed: u64,
    ) -> Result<MonteCarlo> {
        let factor = verify::sampling_factor(w_cov)?;
        let rates = verify::rates(
            &self.sampler(w_mean, &factor),
            &verify::TaskSpaceConstraints::new(self),
            n_samples,
            seed,
        )?;
        Ok(MonteCarlo::from_rates(&rates, n_samples, seed))
    }

    /// The sampling verification ([`super::verify`]) of a weight distribution: every constraint
    /// of every step (ranges, repellers at the per-step bound, walls, waypoints), p̂ ≥ α − k·SE.
    ///
    /// # Errors
    /// As [`verify::verify`] and [`verify::sampling_factor`].
    pub fn verify(
        &self,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
        opts: &VerifyOptions,
    ) -> Result<Verification> {
        let factor = verify::sampling_factor(w_cov)?;
        verify::verify(
            &self.sampler(w_mean, &factor),
            &verify::TaskSpaceConstraints::new(self),
            opts,
        )
    }

    fn sampler<'a>(
        &'a self,
        w_mean: &'a DVector<f64>,
        factor: &'a DMatrix<f64>,
    ) -> verify::WeightSampler<'a> {
        const NO_NOISE: [f64; 10] = [0.0; 10];
        verify::WeightSampler {
            basis: &self.basis,
            w_mean,
            w_factor: factor,
            noise_var: &NO_NOISE[..self.n_dims()],
        }
    }

    /// Corner-set probabilities F_j of every step's constraints at the marginals of a weight
    /// distribution: the same yardstick for every method.
    ///
    /// # Errors
    /// As [`TaskSpaceProblem::marginals_of`].
    pub fn step_probabilities(
        &self,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
    ) -> Result<Vec<Vec<f64>>> {
        let m = self.marginals_of(w_mean, w_cov)?;
        let mut e = Evaluation::default();
        Ok(self
            .step_sets_at(&m, &self.obstacle_sides())
            .iter()
            .enumerate()
            .map(|(t, (set, _))| {
                set.evaluate(&m.mu_at(t), &m.sigma_at(t), false, &mut e);
                e.probabilities.clone()
            })
            .collect())
    }
}
