//! Table 4's output: Figure 4b, the CSV, the text table and the JSON encoding.

use super::PAPER;
use super::problems::promp_marginals;
use super::records::Row;
use crate::Result;
use crate::plot::{Figure, MarkerShape, Markers, Panel, Series, Stroke};
use crate::problems::Problem;
use std::fmt::Write;
use tcpromp::optimize::robot::PrompOptimization;

/// Figure 4b: initial vs optimised (ours) joint mean ± 2σ over the steps, for the four joints
/// whose mean moves most at the feature steps.
pub(super) fn figure(problem: &Problem, r: &PrompOptimization) -> Figure {
    let m0 = promp_marginals(&problem.promp);
    let m1 = promp_marginals(&r.promp);
    let n_dofs = problem.promp.n_dofs();
    let feats = &r.marginals.feature_steps;
    let mut change: Vec<(f64, usize)> = (0..n_dofs)
        .map(|k| {
            let c = feats
                .iter()
                .map(|&t| {
                    (m1.mu[t][k] - m0.mu[t][k]).abs() + (m1.sigma[t][k] - m0.sigma[t][k]).abs()
                })
                .fold(0.0, f64::max);
            (c, k)
        })
        .collect();
    change.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut joints: Vec<usize> = change.iter().take(4).map(|c| c.1).collect();
    joints.sort_unstable();
    let band = |m: &tcpromp::promp::FullMarginals, k: usize, s: f64| -> Vec<(f64, f64)> {
        (0..m.n_steps())
            .map(|t| (t as f64, m.mu[t][k] + s * 2.0 * m.sigma[t][k]))
            .collect()
    };
    let blue = "#1f77b4".to_string();
    let green = "#2ca02c".to_string();
    let panels = joints
        .iter()
        .map(|&k| {
            let mut series = Vec::new();
            for (m, color, name) in [(&m0, &blue, "initial"), (&m1, &green, "optimised (ours)")] {
                series.push(Series {
                    label: format!("{name} mean"),
                    points: band(m, k, 0.0),
                    color: color.clone(),
                    width: 2.5,
                    stroke: Stroke::Solid,
                });
                for s in [-1.0, 1.0] {
                    series.push(Series {
                        label: if s > 0.0 {
                            format!("{name} ±2σ")
                        } else {
                            String::new()
                        },
                        points: band(m, k, s),
                        color: color.clone(),
                        width: 1.0,
                        stroke: Stroke::Dashed,
                    });
                }
            }
            Panel {
                title: format!("joint {}", k + 1),
                x_label: "step".into(),
                y_label: "q (rad)".into(),
                series,
                markers: vec![Markers {
                    label: "feature steps".into(),
                    points: feats.iter().map(|&t| (t as f64, m1.mu[t][k])).collect(),
                    color: "#d62728".into(),
                    shape: MarkerShape::Dot,
                }],
                ..Panel::default()
            }
        })
        .collect();
    Figure {
        title: format!(
            "Fig. 4b: {} configuration {} — initial vs optimised ProMP (mean ± 2σ)",
            problem.spec.scenario, problem.spec.configuration
        ),
        panels,
    }
}

pub(super) fn to_json<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_json::to_string_pretty(v)
        .map_err(|e| tcpromp::Error::invalid("table4 JSON", e.to_string()).into())
}

pub(super) fn fmt_pct(v: f64) -> String {
    format!("{:.2}%", 100.0 * v)
}

/// `table4.csv`: one line per row.
pub(super) fn csv(rows: &[Row]) -> String {
    let mut csv = String::from(
        "scenario,method,optimized_parameters,optimization_time_s_mean,optimization_time_s_std,success_rate,range_kept_mean,range_kept_std,n,alg2_success_rate\n",
    );
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{:.1},{:.6},{:.6},{:.4},{:.4},{:.4},{},{}",
            r.scenario,
            r.method,
            r.optimized_parameters,
            r.optimization_time_s_mean,
            r.optimization_time_s_std,
            r.success_rate,
            r.range_kept_mean,
            r.range_kept_std,
            r.n,
            r.alg2_success_rate
                .map_or(String::new(), |v| format!("{v:.4}"))
        );
    }
    csv
}

/// The text table: one line per row, the paper's values beside ours.
pub(super) fn table_text(rows: &[Row], text: &mut String) {
    let _ = writeln!(
        *text,
        "{:<10} {:<7} {:>16} {:>22} {:>8} {:>8} {:>16} | paper: params, time, success, range kept",
        "scenario", "method", "params", "time (s)", "sampled", "alg2", "range kept"
    );
    for r in rows {
        let paper = PAPER
            .iter()
            .find(|p| p.0 == r.scenario && p.1 == r.method)
            .map(|p| format!("{}, {}, {}, {}", p.2, p.3, p.4, p.5))
            .unwrap_or_default();
        let _ = writeln!(
            *text,
            "{:<10} {:<7} {:>9.0} ± {:<4.0} {:>10.4} ± {:<9.4} {:>8} {:>8} {:>7} ± {:<6} | {paper}",
            r.scenario,
            r.method,
            r.optimized_parameters,
            r.optimized_parameters_std,
            r.optimization_time_s_mean,
            r.optimization_time_s_std,
            fmt_pct(r.success_rate),
            r.alg2_success_rate.map_or("—".to_string(), fmt_pct),
            fmt_pct(r.range_kept_mean),
            fmt_pct(r.range_kept_std),
        );
    }
}
