//! The thin adapter that lets ref. \[22\]'s constrained ProMPs ([`crate::cpromp`], which
//! has no entry point for robot problems) run on a [`TaskConstraints`]: the same joint ranges,
//! waypoints, walls and repeller pairs as Algorithm 1, each as one map through which ref. \[22\]'s
//! unscented transform propagates a step's marginal (`../shared/notes/baselines.md`).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_k ≤ b, −q_k ≤ −a | `Item::Limit` | learned joint range [a, b] as two joint-space walls, α_c = 0.025 each |
//! | \|FK(q) − X̄\|² ≤ d² | `Item::Waypoint` | start/end waypoint, α_c = 0.05 |
//! | nᵀFK(q) − b ≤ 0 | `Item::Wall` | virtual wall on the tool point, α_c = 0.05 |
//! | (c(q) + R)² > R² | `Item::Repeller` | repeller of one (link, obstacle) pair, α_c = 0.05 |
//!
//! Ref. \[22\]'s repeller is a squared distance to a centre, Gamma-moment-matched, violated inside
//! the radius R. A link capsule against a cylinder has no centre; the signed clearance c(q)
//! (negative when overlapping) is turned into that form by y = (c + R)² with a constant
//! R = [`REPELLER_OFFSET_M`], so y < R² exactly when c < 0 (the same event Algorithm 1 bounds).
//! The forward kinematics and the clearances of one sigma point are computed once for all of a
//! step's constraints ([`UtConstraints::values`]), so the baseline is not slowed by recomputation.

use crate::cpromp::{self, CpOptions, CpProblem, CpResult, UtConstraints, UtKind};
use nalgebra::{DMatrix, Vector3};
use std::sync::Arc;
use tcpromp::constraints::{Repellers, TaskConstraints};
use tcpromp::optimize::ALPHA;
use tcpromp::optimize::promp::initial_marginals;
use tcpromp::optimize::robot::default_verify_options;
use tcpromp::optimize::verify::{Verification, VerifyOptions, verify_robot};
use tcpromp::promp::{ProMp, ProMpParts};
use tcpromp::robot::{Chain, Kinematics};

/// Offset R (m) of the repeller map y = (c + R)²: larger than any penetration depth of a link
/// capsule into an obstacle in these scenes (capsule radius + cylinder radius < 0.12 m).
pub const REPELLER_OFFSET_M: f64 = 0.25;

#[derive(Debug, Clone)]
enum Item {
    Limit { dof: usize, upper: bool, bound: f64 },
    Waypoint { target: Vector3<f64>, tol_sq: f64 },
    Wall { normal: Vector3<f64>, offset: f64 },
    Repeller { pair: usize, label: String },
}

/// Ref. \[22\]'s view of one step of a robot task.
pub struct RobotUt {
    chain: Arc<Chain>,
    repellers: Option<Repellers>,
    items: Vec<Item>,
}

impl RobotUt {
    /// The constraints of step `t` with initial marginal (μ⁰_t, σ⁰_t): the same set Algorithm 1
    /// gets from [`TaskConstraints::for_step`].
    pub fn new(task: &TaskConstraints, t: usize, mu0: &[f64], sigma0: &[f64]) -> Self {
        let mut items = Vec::new();
        for r in task.joint_ranges(mu0, sigma0) {
            items.push(Item::Limit {
                dof: r.dof,
                upper: true,
                bound: r.upper,
            });
            items.push(Item::Limit {
                dof: r.dof,
                upper: false,
                bound: r.lower,
            });
        }
        for w in task.waypoints.iter().filter(|w| w.step == t) {
            items.push(Item::Waypoint {
                target: w.waypoint.target,
                tol_sq: w.waypoint.tolerance_m.powi(2),
            });
        }
        for w in &task.walls {
            items.push(Item::Wall {
                normal: w.wall.normal,
                offset: w.wall.offset,
            });
        }
        if let Some(r) = &task.repellers {
            for pair in 0..r.n_pairs() {
                items.push(Item::Repeller {
                    pair,
                    label: r.pair_label(pair),
                });
            }
        }
        RobotUt {
            chain: task.chain.clone(),
            repellers: task.repellers.clone(),
            items,
        }
    }
}

impl UtConstraints for RobotUt {
    fn dim(&self) -> usize {
        self.chain.n_dofs()
    }

    fn n_constraints(&self) -> usize {
        self.items.len()
    }

    fn kind(&self, j: usize) -> UtKind {
        match &self.items[j] {
            Item::Limit { .. } | Item::Wall { .. } => UtKind::Wall,
            Item::Waypoint { tol_sq, .. } => UtKind::Waypoint {
                tolerance_sq: *tol_sq,
            },
            Item::Repeller { .. } => UtKind::Repeller {
                radius_sq: REPELLER_OFFSET_M * REPELLER_OFFSET_M,
            },
        }
    }

    fn alpha_c(&self, j: usize) -> f64 {
        match &self.items[j] {
            // Two one-sided limits share the 5 % the range constraint allows.
            Item::Limit { .. } => 0.5 * (1.0 - ALPHA),
            _ => 1.0 - ALPHA,
        }
    }

    fn label(&self, j: usize) -> String {
        match &self.items[j] {
            Item::Limit { dof, upper, .. } => {
                format!(
                    "range q{} {}",
                    dof + 1,
                    if *upper { "upper" } else { "lower" }
                )
            }
            Item::Waypoint { .. } => "waypoint".into(),
            Item::Wall { normal, offset } => format!("wall n={normal:?} b={offset}"),
            Item::Repeller { label, .. } => format!("repeller {label}"),
        }
    }

    fn value(&self, j: usize, x: &[f64], grad: &mut [f64]) -> f64 {
        let n = x.len();
        let m = self.items.len();
        let mut wanted = vec![false; m];
        wanted[j] = true;
        let mut y = vec![0.0; m];
        let mut g = vec![0.0; m * n];
        self.values(x, &wanted, &mut y, &mut g);
        grad.copy_from_slice(&g[j * n..(j + 1) * n]);
        y[j]
    }

    /// The forward kinematics of the sigma point once for all wanted constraints: the tool
    /// position and Jacobian when a waypoint or wall is wanted, the clearances of every repeller
    /// pair with their joint gradients when a repeller is.
    fn values(&self, x: &[f64], wanted: &[bool], y: &mut [f64], grad: &mut [f64]) {
        let n = x.len();
        let wants = |f: fn(&Item) -> bool| self.items.iter().zip(wanted).any(|(i, w)| *w && f(i));
        let need_tool = wants(|i| matches!(i, Item::Waypoint { .. } | Item::Wall { .. }));
        let need_clearance = wants(|i| matches!(i, Item::Repeller { .. }));
        let mut tool = Vector3::zeros();
        let mut tool_jac = vec![Vector3::zeros(); n];
        let (mut clearance, mut clearance_grad) = (Vec::new(), Vec::new());
        if need_tool || need_clearance {
            let mut kin = Kinematics::new(&self.chain);
            self.chain.fk_into(x, &mut kin);
            if need_tool {
                tool = kin.tool().translation.vector;
                kin.point_jacobian_into(self.chain.tool_frame(), &tool, &mut tool_jac);
            }
            if let (true, Some(r)) = (need_clearance, &self.repellers) {
                clearance = vec![0.0; r.n_pairs()];
                clearance_grad = vec![0.0; r.n_pairs() * n];
                r.clearances(&kin, &mut clearance, Some(&mut clearance_grad));
            }
        }
        for (j, item) in self.items.iter().enumerate() {
            if !wanted[j] {
                continue;
            }
            let g = &mut grad[j * n..(j + 1) * n];
            y[j] = match item {
                Item::Limit { dof, upper, bound } => {
                    g.fill(0.0);
                    if *upper {
                        g[*dof] = 1.0;
                        x[*dof] - bound
                    } else {
                        g[*dof] = -1.0;
                        bound - x[*dof]
                    }
                }
                Item::Waypoint { target, .. } => {
                    let d = tool - target;
                    for (gk, col) in g.iter_mut().zip(&tool_jac) {
                        *gk = 2.0 * d.dot(col);
                    }
                    d.norm_squared()
                }
                Item::Wall { normal, offset } => {
                    for (gk, col) in g.iter_mut().zip(&tool_jac) {
                        *gk = normal.dot(col);
                    }
                    normal.dot(&tool) - offset
                }
                Item::Repeller { pair, .. } => {
                    let s = (clearance[*pair] + REPELLER_OFFSET_M).max(0.0);
                    let row = &clearance_grad[pair * n..(pair + 1) * n];
                    for (gk, r) in g.iter_mut().zip(row) {
                        *gk = 2.0 * s * r;
                    }
                    s * s
                }
            };
        }
    }
}

/// What ref. \[22\] produced on a ProMP.
pub struct CpRun {
    /// The optimised ProMP.
    pub promp: ProMp,
    /// The baseline's result (status, rounds, g, λ, KL); its `status` is the unscented
    /// transform's estimate.
    pub result: CpResult,
    /// Wall-clock time of the optimisation (s), the verification excluded.
    pub time_s: f64,
    /// The sampling verification of the optimised ProMP: the verdict a success rests on.
    pub verification: Verification,
}

/// Runs ref. \[22\] on `promp` under `task` (every constraint at every step), then the sampling
/// verification of the result with `verify_opts` (the same check as Algorithm 1's).
///
/// # Errors
/// Those of the baseline, of [`ProMp::from_factor`] for the optimised weights and of the
/// verification.
pub fn run_verified(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &CpOptions,
    verify_opts: &VerifyOptions,
) -> crate::Result<CpRun> {
    let start = std::time::Instant::now();
    let m = promp.marginals();
    let sets: Vec<RobotUt> = (0..promp.n_steps())
        .map(|t| RobotUt::new(task, t, &m.mu[t], &m.sigma[t]))
        .collect();
    let basis: DMatrix<f64> = promp.basis().matrix(promp.n_steps());
    let problem = CpProblem {
        basis: &basis,
        w_mean0: promp.w_mean(),
        w_cov0: promp.w_cov(),
        noise_var: promp.noise_var(),
        steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
    };
    let result = cpromp::optimize(&problem, opts)?;
    let time_s = start.elapsed().as_secs_f64();
    // V = L Lᵀ with L the optimised factor (positive diagonal): the ProMP is built from L, so it
    // is positive definite by construction even where ref. [22] shrinks some of L's diagonal far
    // below the rest (a Cholesky of the product would fail in rounding there).
    let parts = ProMpParts {
        w_mean: result.w_mean.clone(),
        ..promp.parts()
    };
    let optimized = ProMp::from_factor(parts, result.w_cov_factor.clone())?;
    let initial = initial_marginals(promp)?;
    let verification = verify_robot(&optimized, task, &initial, verify_opts)?;
    Ok(CpRun {
        promp: optimized,
        result,
        time_s,
        verification,
    })
}

/// [`run_verified`] with the verification settings of Algorithm 1's robot results
/// ([`default_verify_options`]).
///
/// # Errors
/// As [`run_verified`].
pub fn run(promp: &ProMp, task: &TaskConstraints, opts: &CpOptions) -> crate::Result<CpRun> {
    run_verified(promp, task, opts, &default_verify_options())
}
