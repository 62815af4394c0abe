//! Table 3 (paper §4.3.1): smoothness (Eq. 6) of trajectories generalised from a template through a
//! feature via-point, VMP against our generaliser, on the single-obstacle scene and the three
//! segments of the three-obstacle scene ([`crate::scenarios`] defines tasks and via-point sets).
//!
//! Per scenario the template is the mode's demonstration generalised to the scenario's start and
//! end without via-points; the via-point step is t_via = argmax_t |f_t| of that template. Single
//! obstacle: every mode, every point of its grid (method.md §7); segments: mode `right`, X and Y
//! fixed, Z swept. VMP and both of our variants get the same template and task.
//!
//! Writes `table3.json` (rows `{scenario, method, smoothness_mean, smoothness_std, n}`, method "vmp"
//! or "ours" = the paper's scalar-k variant), `table3.csv`, `table3_via_errors.json` (via-point
//! errors and smoothness of the templates, vmp, ours_paper, ours_exact), `fig6b_vmp_vs_ours.svg`,
//! and the same tables on noise-free demonstrations (`table3_noise_free.json`,
//! `table3_noise_free_via_errors.json`) to separate tracking noise from the methods' own effect.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | f_t | template shape | the template's shape modulation (see `tcpromp::generalize`) |
//! | t_via | `feature_step()` | argmax_t \|f_t\|, the via-point step |
//! | Eq. 6 | [`tcpromp::metrics::smoothness`] | smoothness of a generated trajectory |

use crate::plot::{Circle, Figure, MarkerShape, Markers, Panel, Rect, Series, Stroke, palette};
use crate::scenarios::{self, N_STEPS};
use crate::table2::mean_std;
use crate::{ExperimentOptions, ExperimentSummary, Result};
use nalgebra::Vector3;
use std::fmt::Write;
use tcpromp::demo::{Mode, Trajectory};
use tcpromp::generalize::{MotionGenerator, Task, Template, Variant, ViaPointGeneralizer};
use tcpromp::geometry::Cylinder;
use tcpromp::metrics::{smoothness, via_point_errors};
use tcpromp_baselines::vmp::VmpGenerator;

/// Grid values per varied axis on the single-obstacle scene (`--quick`: 3).
pub const GRID_PER_AXIS: usize = 5;
/// Via-point heights per segment (`--quick`: 4).
pub const SEGMENT_HEIGHTS: usize = 11;

/// One row of `table3.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// "single", "segment_1", "segment_2", "segment_3".
    pub scenario: String,
    /// "vmp" or "ours".
    pub method: String,
    /// Mean Eq. 6 smoothness, m per step³.
    pub smoothness_mean: f64,
    /// Sample standard deviation.
    pub smoothness_std: f64,
    /// Number of via-points (trajectories).
    pub n: usize,
}

/// One row of `table3_via_errors.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ViaErrorRow {
    /// Scenario name.
    pub scenario: String,
    /// "vmp", "ours_paper" or "ours_exact".
    pub method: String,
    /// Mean distance to the via-point at its step, m (`None` for the template itself).
    pub via_error_mean_m: Option<f64>,
    /// Largest distance, m.
    pub via_error_max_m: Option<f64>,
    /// Mean Eq. 6 smoothness, m per step³.
    pub smoothness_mean: f64,
    /// Its sample standard deviation.
    pub smoothness_std: f64,
    /// Number of trajectories.
    pub n: usize,
}

/// The trajectories of one scenario.
struct Scenario {
    name: String,
    /// (mode, template, task) per via-point.
    cases: Vec<(Mode, Trajectory, Task)>,
    obstacles: Vec<Cylinder>,
}

fn scenarios_for(quick: bool, noise_scale: f64, n_steps: usize) -> Result<Vec<Scenario>> {
    let grid_n = if quick { 3 } else { GRID_PER_AXIS };
    let heights = if quick { 4 } else { SEGMENT_HEIGHTS };
    let (start, end) = (scenarios::single_start(), scenarios::single_end());
    let mut single = Vec::new();
    let demos: Vec<Trajectory> = Mode::ALL
        .iter()
        .map(|m| scenarios::prepared_demonstration(*m, noise_scale, n_steps))
        .collect::<tcpromp::Result<_>>()?;
    for (mode, demo) in Mode::ALL.into_iter().zip(&demos) {
        let template = scenarios::template_from(demo, &start, &end)?;
        let step = Template::from_trajectory(&template)?
            .position
            .feature_step();
        for p in scenarios::single_via_grid(mode, &template.positions[step], grid_n) {
            single.push((
                mode,
                template.clone(),
                Task::new(start, end).with_via(step, p),
            ));
        }
    }
    let mut out = vec![Scenario {
        name: "single".into(),
        cases: single,
        obstacles: vec![scenarios::bottle()],
    }];
    for seg in scenarios::segments(heights) {
        let demo = &demos[Mode::ALL
            .iter()
            .position(|m| *m == seg.mode)
            .expect("a mode")];
        let template = scenarios::template_from(demo, &seg.start, &seg.end)?;
        let step = Template::from_trajectory(&template)?
            .position
            .feature_step();
        let cases = seg
            .via_z
            .iter()
            .map(|z| {
                let p = Vector3::new(seg.via_xy[0], seg.via_xy[1], *z);
                (
                    seg.mode,
                    template.clone(),
                    Task::new(seg.start, seg.end).with_via(step, p),
                )
            })
            .collect();
        out.push(Scenario {
            name: seg.name.clone(),
            cases,
            obstacles: vec![seg.obstacle],
        });
    }
    Ok(out)
}

/// Rows, via-point rows and the generated trajectories `[scenario][method][case]`.
type Evaluation = (Vec<Row>, Vec<ViaErrorRow>, Vec<Vec<Vec<Trajectory>>>);

fn evaluate(scenarios: &[Scenario]) -> Result<Evaluation> {
    let vmp = VmpGenerator::default();
    let paper = ViaPointGeneralizer {
        variant: Variant::Paper,
    };
    let exact = ViaPointGeneralizer {
        variant: Variant::Exact,
    };
    let methods: [(&str, &dyn MotionGenerator); 3] = [
        ("vmp", &vmp),
        ("ours_paper", &paper),
        ("ours_exact", &exact),
    ];
    let mut rows = Vec::new();
    let mut via_rows = Vec::new();
    let mut generated: Vec<Vec<Vec<Trajectory>>> = Vec::new();
    for sc in scenarios {
        // The templates themselves (no via-point), to tell the method's share of Eq. 6 from the
        // template's own.
        let own: Vec<f64> = sc
            .cases
            .iter()
            .map(|(_, template, _)| smoothness(&template.positions))
            .collect::<tcpromp::Result<_>>()?;
        let (own_mean, own_std) = mean_std(&own);
        via_rows.push(ViaErrorRow {
            scenario: sc.name.clone(),
            method: "template".into(),
            via_error_mean_m: None,
            via_error_max_m: None,
            smoothness_mean: own_mean,
            smoothness_std: own_std,
            n: own.len(),
        });
        let mut per_method = Vec::new();
        for (name, method) in &methods {
            let mut smooth = Vec::new();
            let mut errors = Vec::new();
            let mut trajectories = Vec::new();
            for (_, template, task) in &sc.cases {
                let tr = method.generate(template, task)?;
                smooth.push(smoothness(&tr.positions)?);
                errors.extend(via_point_errors(&tr.positions, &task.via_points)?);
                trajectories.push(tr);
            }
            let (mean, std) = mean_std(&smooth);
            if *name != "ours_exact" {
                rows.push(Row {
                    scenario: sc.name.clone(),
                    method: if *name == "vmp" { "vmp" } else { "ours" }.into(),
                    smoothness_mean: mean,
                    smoothness_std: std,
                    n: smooth.len(),
                });
            }
            via_rows.push(ViaErrorRow {
                scenario: sc.name.clone(),
                method: (*name).into(),
                via_error_mean_m: Some(mean_std(&errors).0),
                via_error_max_m: Some(errors.iter().copied().fold(0.0, f64::max)),
                smoothness_mean: mean,
                smoothness_std: std,
                n: smooth.len(),
            });
            per_method.push(trajectories);
        }
        generated.push(per_method);
    }
    Ok((rows, via_rows, generated))
}

fn summary_text(title: &str, scenarios: &[Scenario], via_rows: &[ViaErrorRow]) -> String {
    let mut text = format!(
        "{title}\n{:<11} {:>16} {:>18} {:>18} {:>18}  via-point error mean / max (m): paper k, exact\n",
        "scenario", "template", "VMP", "ours (paper k)", "ours (exact)"
    );
    for sc in scenarios {
        let row = |m: &str| {
            via_rows
                .iter()
                .find(|r| r.scenario == sc.name && r.method == m)
        };
        let cell = |m: &str| {
            row(m)
                .map(|r| {
                    format!(
                        "{:.4} ± {:.4}",
                        r.smoothness_mean * 1e3,
                        r.smoothness_std * 1e3
                    )
                })
                .unwrap_or_default()
        };
        let err = |m: &str| {
            row(m)
                .and_then(|r| {
                    Some(format!(
                        "{:.2e} / {:.2e}",
                        r.via_error_mean_m?, r.via_error_max_m?
                    ))
                })
                .unwrap_or_default()
        };
        let _ = writeln!(
            text,
            "{:<11} {:>16} {:>18} {:>18} {:>18}  {}, {}",
            sc.name,
            cell("template"),
            cell("vmp"),
            cell("ours_paper"),
            cell("ours_exact"),
            err("ours_paper"),
            err("ours_exact")
        );
    }
    text
}

/// Runs Table 3 (and the same runs on noise-free demonstrations, `table3_noise_free.json`).
///
/// # Errors
/// Generation or file errors.
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    let scenarios = scenarios_for(opts.quick, 1.0, N_STEPS)?;
    let (rows, via_rows, generated) = evaluate(&scenarios)?;
    let clean_scenarios = scenarios_for(opts.quick, 0.0, N_STEPS)?;
    let (clean_rows, clean_via_rows, _) = evaluate(&clean_scenarios)?;
    let dir = &opts.out_dir;
    let mut outputs = crate::Outputs::new(dir);
    outputs.write_json("table3.json", &rows)?;
    let mut csv = String::from("scenario,method,smoothness_mean,smoothness_std,n\n");
    for r in &rows {
        let _ = writeln!(
            csv,
            "{},{},{:.9},{:.9},{}",
            r.scenario, r.method, r.smoothness_mean, r.smoothness_std, r.n
        );
    }
    outputs.write("table3.csv", csv)?;
    outputs.write_json("table3_via_errors.json", &via_rows)?;
    outputs.write(
        "fig6b_vmp_vs_ours.svg",
        figure_6b(&scenarios, &generated).to_svg(),
    )?;
    outputs.write_json("table3_noise_free.json", &clean_rows)?;
    outputs.write_json("table3_noise_free_via_errors.json", &clean_via_rows)?;

    let mut text = summary_text(
        &format!("Table 3: smoothness (Eq. 6), mm per step³ (files hold m), T = {N_STEPS}"),
        &scenarios,
        &via_rows,
    );
    text.push_str(&summary_text(
        "Same, noise-free demonstrations (table3_noise_free.json)",
        &clean_scenarios,
        &clean_via_rows,
    ));
    Ok(ExperimentSummary {
        files: outputs.into_files(),
        text,
    })
}

/// Figure 6b: one representative via-point per mode (single obstacle) and per segment: VMP dashed,
/// ours with the paper's scalar k solid, ours exact dotted, via-points as dots.
fn figure_6b(scenarios: &[Scenario], generated: &[Vec<Vec<Trajectory>>]) -> Figure {
    let mk = |title: &str, y_label: &str| Panel {
        title: title.into(),
        x_label: "x (m)".into(),
        y_label: y_label.into(),
        equal_aspect: true,
        ..Panel::default()
    };
    let mut panels = vec![
        mk("single obstacle, top view (left, right)", "y (m)"),
        mk("single obstacle, side view (above)", "z (m)"),
        mk("three obstacles, top view (segments)", "y (m)"),
        mk("three obstacles, side view (segments)", "z (m)"),
    ];
    for (s, sc) in scenarios.iter().enumerate() {
        let is_single = sc.name == "single";
        let (top, side) = if is_single { (0, 1) } else { (2, 3) };
        for c in &sc.obstacles {
            panels[top].circles.push(Circle {
                center: (c.x, c.y),
                radius: c.radius,
                fill: "#9ecae1".into(),
            });
            panels[side].rects.push(Rect {
                min: (c.x - c.radius, c.z_min),
                max: (c.x + c.radius, c.z_max),
                fill: "#9ecae1".into(),
            });
        }
        let modes: Vec<Mode> = if is_single {
            Mode::ALL.to_vec()
        } else {
            vec![Mode::Right]
        };
        for (mi, mode) in modes.iter().enumerate() {
            // The case of this mode whose via-point lies farthest from the template.
            let Some(case) = sc
                .cases
                .iter()
                .enumerate()
                .filter(|(_, c)| c.0 == *mode)
                .max_by(|a, b| {
                    let d = |c: &(Mode, Trajectory, Task)| {
                        let v = c.2.via_points[0];
                        (c.1.positions[v.step] - v.position).norm()
                    };
                    d(a.1).total_cmp(&d(b.1))
                })
                .map(|(i, _)| i)
            else {
                continue;
            };
            let panel = if !is_single {
                None
            } else if *mode == Mode::Above {
                Some(side)
            } else {
                Some(top)
            };
            let targets: Vec<usize> = panel.map_or(vec![top, side], |p| vec![p]);
            let color = palette(if is_single { mi } else { s + 2 });
            let label = if is_single {
                mode.to_string()
            } else {
                sc.name.clone()
            };
            for p in targets {
                let proj = |v: &Vector3<f64>| if p % 2 == 0 { (v.x, v.y) } else { (v.x, v.z) };
                // (method index in `generated`, its name, line width, stroke), in drawing order.
                for (m, method, width, stroke) in [
                    (1, "ours (paper k)", 2.8, Stroke::Solid),
                    (2, "ours (exact)", 2.2, Stroke::Dotted),
                    (0, "VMP", 1.4, Stroke::Dashed),
                ] {
                    panels[p].series.push(Series {
                        label: format!("{label}: {method}"),
                        points: generated[s][m][case].positions.iter().map(proj).collect(),
                        color: color.clone(),
                        width,
                        stroke,
                    });
                }
                panels[p].markers.push(Markers {
                    label: "via-point".into(),
                    points: sc.cases[case]
                        .2
                        .via_points
                        .iter()
                        .map(|v| proj(&v.position))
                        .collect(),
                    color: "black".into(),
                    shape: MarkerShape::Dot,
                });
            }
        }
    }
    Figure {
        title: "Figure 6b: VMP vs ours through feature via-points".into(),
        panels,
    }
}
