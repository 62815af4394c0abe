//! Ref. \[22\]'s view of a task-space problem (identity kinematics): repellers and waypoints as
//! squared distances, walls as nᵀx − b.

use super::{UtConstraints, UtKind};
use tcpromp::optimize::ALPHA;
use tcpromp::optimize::task_space::TaskSpaceProblem;

/// The constraints of one step.
#[derive(Debug, Clone)]
pub struct TaskSpaceUt {
    n_dims: usize,
    items: Vec<Item>,
}

#[derive(Debug, Clone)]
enum Item {
    Repeller {
        center: Vec<f64>,
        radius_sq: f64,
        alpha_c: f64,
        index: usize,
    },
    Wall {
        normal: Vec<f64>,
        offset: f64,
        index: usize,
    },
    Waypoint {
        point: Vec<f64>,
        tolerance_sq: f64,
        index: usize,
    },
    Limit {
        normal: Vec<f64>,
        offset: f64,
        label: String,
    },
}

/// One [`TaskSpaceUt`] per step: every repeller and wall at every step, waypoints at their
/// step. α_c = `violation_probability_max` for repellers, 1 − 0.95 for walls and waypoints.
/// With `problem.range_constraints`, the prior range μ⁰ ± 2σ⁰ of each dimension as two
/// one-sided joint-limit constraints of ref. \[22\] with α_c = (1 − 0.95)/2 each, so that both
/// methods ask for the same 95 % range probability.
pub fn step_constraints(problem: &TaskSpaceProblem) -> Vec<TaskSpaceUt> {
    let f = &problem.file;
    let ranges = problem.prior_ranges();
    (0..problem.n_steps())
        .map(|t| {
            let mut items = Vec::new();
            if problem.range_constraints {
                for (k, &(lo, hi)) in ranges[t].iter().enumerate() {
                    let mut e = vec![0.0; f.n_dims];
                    e[k] = 1.0;
                    items.push(Item::Limit {
                        normal: e.clone(),
                        offset: hi,
                        label: format!("range x{k} upper"),
                    });
                    e[k] = -1.0;
                    items.push(Item::Limit {
                        normal: e,
                        offset: -lo,
                        label: format!("range x{k} lower"),
                    });
                }
            }
            for (i, r) in f.repellers.iter().enumerate() {
                items.push(Item::Repeller {
                    center: r.center.clone(),
                    radius_sq: r.radius * r.radius,
                    alpha_c: f.violation_probability_max,
                    index: i,
                });
            }
            for (i, w) in f.walls.iter().enumerate() {
                items.push(Item::Wall {
                    normal: w.normal.clone(),
                    offset: w.offset,
                    index: i,
                });
            }
            for (i, w) in f.waypoints.iter().enumerate() {
                if w.step == t {
                    items.push(Item::Waypoint {
                        point: w.point.clone(),
                        tolerance_sq: w.tolerance * w.tolerance,
                        index: i,
                    });
                }
            }
            TaskSpaceUt {
                n_dims: f.n_dims,
                items,
            }
        })
        .collect()
}

/// Runs ref. \[22\] on a task-space problem and builds the same report as Algorithm 1's.
///
/// # Errors
/// As [`super::optimize`] and [`TaskSpaceProblem::report`].
pub fn run(
    problem: &TaskSpaceProblem,
    opts: &super::CpOptions,
    n_samples: usize,
    seed: u64,
) -> crate::Result<tcpromp::optimize::task_space::TaskSpaceReport> {
    let start = std::time::Instant::now();
    let sets = step_constraints(problem);
    let noise = vec![0.0; problem.n_dims()];
    let cp = super::CpProblem {
        basis: &problem.basis,
        w_mean0: &problem.w_mean,
        w_cov0: &problem.w_cov,
        noise_var: &noise,
        steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
    };
    let r = super::optimize(&cp, opts)?;
    let time_s = start.elapsed().as_secs_f64();
    let steps: Vec<serde_json::Value> = r
        .g
        .iter()
        .zip(&r.lambda)
        .enumerate()
        .map(|(t, (g, l))| {
            serde_json::json!({
                "step": t,
                "labels": (0..sets[t].n_constraints()).map(|j| sets[t].label(j)).collect::<Vec<_>>(),
                "g": g,
                "lambda": l,
            })
        })
        .collect();
    let details = serde_json::json!({
        "status": r.status,
        "rounds": r.rounds,
        "iterations": r.iterations,
        "evaluations": r.evaluations,
        "lbfgs_status": r.lbfgs_status,
        "optimized_parameters": r.optimized_parameters,
        "options": opts,
    });
    Ok(problem.report(
        "cpromp",
        &r.w_mean,
        &r.w_cov,
        time_s,
        r.optimized_parameters,
        r.status == super::CpStatus::Feasible,
        serde_json::Value::Array(steps),
        details,
        n_samples,
        seed,
    )?)
}

impl UtConstraints for TaskSpaceUt {
    fn dim(&self) -> usize {
        self.n_dims
    }
    fn n_constraints(&self) -> usize {
        self.items.len()
    }
    fn kind(&self, j: usize) -> UtKind {
        match &self.items[j] {
            Item::Repeller { radius_sq, .. } => UtKind::Repeller {
                radius_sq: *radius_sq,
            },
            Item::Wall { .. } | Item::Limit { .. } => UtKind::Wall,
            Item::Waypoint { tolerance_sq, .. } => UtKind::Waypoint {
                tolerance_sq: *tolerance_sq,
            },
        }
    }
    fn alpha_c(&self, j: usize) -> f64 {
        match &self.items[j] {
            Item::Repeller { alpha_c, .. } => *alpha_c,
            Item::Limit { .. } => 0.5 * (1.0 - ALPHA),
            _ => 1.0 - ALPHA,
        }
    }
    fn label(&self, j: usize) -> String {
        match &self.items[j] {
            Item::Repeller { index, .. } => format!("repeller {index}"),
            Item::Wall { index, .. } => format!("wall {index}"),
            Item::Waypoint { index, .. } => format!("waypoint {index}"),
            Item::Limit { label, .. } => label.clone(),
        }
    }
    fn value(&self, j: usize, x: &[f64], grad: &mut [f64]) -> f64 {
        match &self.items[j] {
            Item::Repeller { center: p, .. } | Item::Waypoint { point: p, .. } => {
                let mut s = 0.0;
                for k in 0..x.len() {
                    let e = x[k] - p[k];
                    grad[k] = 2.0 * e;
                    s += e * e;
                }
                s
            }
            Item::Wall { normal, offset, .. } | Item::Limit { normal, offset, .. } => {
                grad.copy_from_slice(normal);
                x.iter().zip(normal).map(|(a, b)| a * b).sum::<f64>() - offset
            }
        }
    }
}
