//! The robot's constraints checked on sampled joint configurations ([`RobotConstraints`]) and
//! the verification of an optimised ProMP ([`verify_robot`]).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_t | sampled joint configuration of step t | checked by `StepConstraints::holds_at` |

use super::*;

/// The robot constraints of a task at every step, as Algorithm 1 built them from the initial
/// marginals (learned joint ranges from μ⁰ ± 2σ⁰), checked on sampled joint configurations with
/// [`StepConstraints::holds_at`] (forward kinematics and link–obstacle clearances).
pub struct RobotConstraints {
    sets: Vec<StepConstraints>,
    descriptions: Vec<StepDescription>,
}

impl RobotConstraints {
    /// The constraints of `task` at every step of the initial marginals `initial`.
    ///
    /// # Errors
    /// As [`TaskConstraints::for_steps`].
    pub fn new(task: &TaskConstraints, initial: &Marginals) -> Result<Self> {
        let sets = task.for_steps(&initial.mu, &initial.sigma)?;
        let descriptions = sets
            .iter()
            .map(|s| {
                let mut kinds = Vec::with_capacity(s.n_constraints());
                kinds.extend(std::iter::repeat_n(
                    ConstraintKind::Range,
                    s.joint_ranges().len(),
                ));
                kinds.extend(std::iter::repeat_n(
                    ConstraintKind::Waypoint,
                    s.waypoints().len(),
                ));
                kinds.extend(std::iter::repeat_n(ConstraintKind::Wall, s.walls().len()));
                kinds.resize(s.n_constraints(), ConstraintKind::Repeller);
                StepDescription {
                    labels: (0..s.n_constraints()).map(|j| s.label(j)).collect(),
                    kinds,
                    alpha: vec![task.alpha; s.n_constraints()],
                }
            })
            .collect();
        Ok(Self { sets, descriptions })
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.sets.len()
    }
}

impl SampledConstraints for RobotConstraints {
    fn n_dofs(&self) -> usize {
        self.sets.first().map_or(0, |s| s.n_dofs())
    }

    fn describe(&self, t: usize) -> &StepDescription {
        &self.descriptions[t]
    }

    fn check(&self, t: usize, x: &[&[f64]], holds: &mut [u64], violated: &mut [u64]) {
        let set = &self.sets[t];
        let kinds = &self.descriptions[t].kinds;
        let mut kin = Kinematics::new(set.chain());
        let mut q = vec![0.0; x.len()];
        let mut clearance = Vec::new();
        let mut ok = vec![false; holds.len()];
        for (b, v) in violated.iter_mut().enumerate() {
            for (qk, xk) in q.iter_mut().zip(x) {
                *qk = xk[b];
            }
            set.holds_at(&q, &mut kin, &mut clearance, &mut ok);
            for ((h, o), kind) in holds.iter_mut().zip(&ok).zip(kinds) {
                if *o {
                    *h += 1;
                } else {
                    *v |= kind.bit();
                }
            }
        }
    }
}

/// Verifies a joint-space ProMP (μ_w, Σ_w = L Lᵀ, Ψ of its own steps, Σ_n) under a task's robot
/// constraints built from the initial marginals `initial`.
///
/// # Errors
/// As [`RobotConstraints::new`] and [`verify`].
pub fn verify_robot(
    promp: &crate::promp::ProMp,
    task: &TaskConstraints,
    initial: &Marginals,
    opts: &VerifyOptions,
) -> Result<Verification> {
    if initial.n_steps() != promp.n_steps() || initial.n_dofs() != promp.n_dofs() {
        return Err(Error::DimensionMismatch {
            what: "verification: initial marginals (n_steps × n_dofs)".into(),
            expected: promp.n_steps() * promp.n_dofs(),
            found: initial.n_steps() * initial.n_dofs(),
        });
    }
    let constraints = RobotConstraints::new(task, initial)?;
    let basis = promp.basis().matrix(promp.n_steps());
    verify(
        &WeightSampler {
            basis: &basis,
            w_mean: promp.w_mean(),
            w_factor: promp.w_cov_factor(),
            noise_var: promp.noise_var(),
        },
        &constraints,
        opts,
    )
}
