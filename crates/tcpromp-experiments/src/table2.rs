//! Table 2 (paper §4.3.1): similarity (Eq. 5) of template trajectories generated for new start and
//! end points, DMP against our generaliser, in five buckets of the relative offset r.
//!
//! For each mode and bucket, [`CONFIGS_PER_BUCKET`] configurations (fewer with `--quick`) draw
//! r ~ U[bucket) and move the demonstration's start and end by r·D each, in independent uniformly
//! random 3-D directions (D = the demonstration's start–end distance), redrawn until the moved
//! point is a task point of the single-obstacle scene ([`is_task_point`]: inside its virtual
//! walls, so above the table, and not inside the bottle). Each method generates the
//! T-step trajectory; its similarity to the demonstration is pooled over the three modes.
//!
//! Writes `table2.json` (rows `{bucket, method, similarity_mean, similarity_std, n}`), `table2.csv`,
//! `table2_configs.csv` (every configuration, including the DMP without its goal-span guard),
//! `fig2b_templates.svg` and `fig6a_dmp_vs_ours.svg`.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | r | `r` | relative offset of the new start and end, drawn in a [`BUCKETS`] interval |
//! | D | start–end distance | of the demonstration (m) |
//! | T | `N_STEPS` | steps of every generated trajectory |
//! | Eq. 5 | [`tcpromp::metrics::similarity`] | similarity of a generated trajectory to the demonstration |

use crate::plot::{Circle, Figure, MarkerShape, Markers, Panel, Rect, Series, Stroke, palette};
use crate::scenarios::{self, N_STEPS};
use crate::{ExperimentOptions, ExperimentSummary, Result};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::fmt::Write;
use tcpromp::demo::{Mode, Trajectory};
use tcpromp::generalize::{MotionGenerator, Task, ViaPointGeneralizer};
use tcpromp::metrics::similarity;
use tcpromp_baselines::dmp::{DmpConfig, DmpGenerator};

/// Configurations per mode and bucket (paper: 20).
pub const CONFIGS_PER_BUCKET: usize = 20;
/// Configurations per mode and bucket with `--quick`.
pub const QUICK_CONFIGS_PER_BUCKET: usize = 4;
/// Horizontal clearance a moved start or end point keeps from the bottle's side (or height above
/// its top), m.
pub const BOTTLE_CLEARANCE_M: f64 = 0.02;
/// Direction draws per point before the offset goes straight up instead (a bound for a
/// demonstration whose own start or end lies where few directions leave a task point).
const MAX_DIRECTION_DRAWS: usize = 1000;
/// The offset buckets [lo, hi) of r (the last one closed).
pub const BUCKETS: [(f64, f64); 5] = [(0.0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 1.0)];

/// One row of `table2.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// "0.0-0.2" … "0.8-1.0".
    pub bucket: String,
    /// "dmp" or "ours".
    pub method: String,
    /// Mean Eq. 5 similarity.
    pub similarity_mean: f64,
    /// Sample standard deviation.
    pub similarity_std: f64,
    /// Number of configurations (all modes).
    pub n: usize,
}

/// One generated configuration (for `table2_configs.csv` and the figures).
#[derive(Debug, Clone)]
struct Config {
    mode: Mode,
    bucket: usize,
    r: f64,
    task: Task,
}

/// Mean and sample standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 {
        values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

fn bucket_name(b: (f64, f64)) -> String {
    format!("{:.1}-{:.1}", b.0, b.1)
}

fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
        let n: f64 = v.norm();
        if n > 1e-9 {
            return v / n;
        }
    }
}

/// Whether `p` is a start or end point of a task in the single-obstacle scene: inside the
/// scene's virtual walls ([`scenarios::WALL_Y`], [`scenarios::WALL_Z`]; the lower z wall keeps it
/// above the table) and at least [`BOTTLE_CLEARANCE_M`] beside or above the bottle.
pub fn is_task_point(p: &Vector3<f64>) -> bool {
    let b = scenarios::bottle();
    let (y_lo, y_hi) = scenarios::WALL_Y;
    let (z_lo, z_hi) = scenarios::WALL_Z;
    let beside = (p.x - b.x).hypot(p.y - b.y) >= b.radius + BOTTLE_CLEARANCE_M;
    let above = p.z >= b.z_max + BOTTLE_CLEARANCE_M;
    p.y > y_lo && p.y < y_hi && p.z > z_lo && p.z < z_hi && (beside || above)
}

/// `point` moved by `offset_m` in a uniformly random direction among those that leave it a task
/// point ([`is_task_point`]; rejection sampling).
fn moved_task_point(point: &Vector3<f64>, offset_m: f64, rng: &mut ChaCha8Rng) -> Vector3<f64> {
    for _ in 0..MAX_DIRECTION_DRAWS {
        let moved = point + random_unit(rng) * offset_m;
        if is_task_point(&moved) {
            return moved;
        }
    }
    point + Vector3::z() * offset_m
}

fn configurations(demos: &[(Mode, Trajectory)], per_bucket: usize, seed: u64) -> Vec<Config> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for (mode, demo) in demos {
        let (start, end) = (demo.start(), demo.end());
        let distance = (end - start).norm();
        for (b, (lo, hi)) in BUCKETS.iter().enumerate() {
            for _ in 0..per_bucket {
                let r = rng.random_range(*lo..*hi);
                let new_start = moved_task_point(&start, r * distance, &mut rng);
                let new_end = moved_task_point(&end, r * distance, &mut rng);
                out.push(Config {
                    mode: *mode,
                    bucket: b,
                    r,
                    task: Task::new(new_start, new_end),
                });
            }
        }
    }
    out
}

/// Runs Table 2.
///
/// # Errors
/// Generation or file errors.
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    let per_bucket = if opts.quick {
        QUICK_CONFIGS_PER_BUCKET
    } else {
        CONFIGS_PER_BUCKET
    };
    let demos: Vec<(Mode, Trajectory)> = Mode::ALL
        .iter()
        .map(|m| Ok((*m, scenarios::demonstration(*m)?)))
        .collect::<tcpromp::Result<_>>()?;
    let configs = configurations(&demos, per_bucket, opts.seed);
    let ours = ViaPointGeneralizer::default();
    let dmp = DmpGenerator::default();
    let dmp_unguarded = DmpGenerator {
        config: DmpConfig {
            min_goal_span_m: 0.0,
            ..DmpConfig::default()
        },
    };
    let methods: [(&str, &dyn MotionGenerator); 3] = [
        ("dmp", &dmp),
        ("ours", &ours),
        ("dmp_unguarded", &dmp_unguarded),
    ];
    // similarities[method][config]
    let mut similarities = vec![Vec::with_capacity(configs.len()); methods.len()];
    let mut generated: Vec<Vec<Trajectory>> = vec![Vec::new(); methods.len()];
    for config in &configs {
        let demo = &demos
            .iter()
            .find(|(m, _)| *m == config.mode)
            .expect("every mode")
            .1;
        for (k, (_, method)) in methods.iter().enumerate() {
            let tr = method.generate(demo, &config.task)?;
            similarities[k].push(similarity(&tr.positions, &demo.positions)?);
            generated[k].push(tr);
        }
    }
    let mut rows = Vec::new();
    for (b, bucket) in BUCKETS.iter().enumerate() {
        for (k, (name, _)) in methods.iter().enumerate().take(2) {
            let values: Vec<f64> = configs
                .iter()
                .zip(&similarities[k])
                .filter(|(c, _)| c.bucket == b)
                .map(|(_, s)| *s)
                .collect();
            let (mean, std) = mean_std(&values);
            rows.push(Row {
                bucket: bucket_name(*bucket),
                method: (*name).to_string(),
                similarity_mean: mean,
                similarity_std: std,
                n: values.len(),
            });
        }
    }
    let dir = &opts.out_dir;
    let mut outputs = crate::Outputs::new(dir);
    outputs.write_json("table2.json", &rows)?;
    let mut csv = String::from("bucket,method,similarity_mean,similarity_std,n\n");
    for r in &rows {
        let _ = writeln!(
            csv,
            "{},{},{:.6},{:.6},{}",
            r.bucket, r.method, r.similarity_mean, r.similarity_std, r.n
        );
    }
    outputs.write("table2.csv", csv)?;
    let mut details = String::from(
        "mode,bucket,config,r,direction_change_deg,length_ratio,method,similarity,\
         start_x,start_y,start_z,end_x,end_y,end_z\n",
    );
    for (i, c) in configs.iter().enumerate() {
        // How much the start → end chord turned and stretched: what bounds Eq. 5 for any method
        // that keeps the demonstration's shape.
        let demo = &demos
            .iter()
            .find(|(m, _)| *m == c.mode)
            .expect("every mode")
            .1;
        let (old, new) = (demo.end() - demo.start(), c.task.end - c.task.start);
        let turn_deg = old.angle(&new).to_degrees();
        let length_ratio = new.norm() / old.norm();
        for (k, (name, _)) in methods.iter().enumerate() {
            let _ = writeln!(
                details,
                "{},{},{},{:.6},{:.3},{:.4},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                c.mode,
                bucket_name(BUCKETS[c.bucket]),
                i,
                c.r,
                turn_deg,
                length_ratio,
                name,
                similarities[k][i],
                c.task.start.x,
                c.task.start.y,
                c.task.start.z,
                c.task.end.x,
                c.task.end.y,
                c.task.end.z
            );
        }
    }
    outputs.write("table2_configs.csv", details)?;
    outputs.write("fig2b_templates.svg", figure_2b()?.to_svg())?;
    outputs.write(
        "fig6a_dmp_vs_ours.svg",
        figure_6a(&demos, &configs, &generated).to_svg(),
    )?;

    let mut text = format!(
        "Table 2: similarity (Eq. 5), {per_bucket} configurations per mode and bucket, T = {N_STEPS}\n\
         {:<10} {:>20} {:>20} {:>20}\n",
        "bucket", "DMP", "ours", "DMP (no span guard)"
    );
    // Reference: each method at the demonstration's own start and end (r = 0).
    let mut own = Vec::new();
    for (_, method) in &methods {
        let values: Vec<f64> = demos
            .iter()
            .map(|(_, d)| {
                let tr = method.generate(d, &Task::new(d.start(), d.end()))?;
                similarity(&tr.positions, &d.positions)
            })
            .collect::<tcpromp::Result<_>>()?;
        let (m, s) = mean_std(&values);
        own.push(format!("{m:.4} ± {s:.4}"));
    }
    let _ = writeln!(
        text,
        "{:<10} {:>20} {:>20} {:>20}",
        "r = 0", own[0], own[1], own[2]
    );
    for (b, bucket) in BUCKETS.iter().enumerate() {
        let cell = |k: usize| {
            let v: Vec<f64> = configs
                .iter()
                .zip(&similarities[k])
                .filter(|(c, _)| c.bucket == b)
                .map(|(_, s)| *s)
                .collect();
            let (m, s) = mean_std(&v);
            format!("{m:.4} ± {s:.4}")
        };
        let _ = writeln!(
            text,
            "{:<10} {:>20} {:>20} {:>20}",
            bucket_name(*bucket),
            cell(0),
            cell(1),
            cell(2)
        );
    }
    Ok(ExperimentSummary {
        files: outputs.into_files(),
        text,
    })
}

fn xy(points: &[Vector3<f64>]) -> Vec<(f64, f64)> {
    points.iter().map(|p| (p.x, p.y)).collect()
}

fn xz(points: &[Vector3<f64>]) -> Vec<(f64, f64)> {
    points.iter().map(|p| (p.x, p.z)).collect()
}

/// Obstacle drawings of the single-obstacle scene for a top (x–y) and side (x–z) panel.
fn bottle_shapes(top: &mut Panel, side: &mut Panel) {
    let b = scenarios::bottle();
    top.circles.push(Circle {
        center: (b.x, b.y),
        radius: b.radius,
        fill: "#9ecae1".into(),
    });
    side.rects.push(Rect {
        min: (b.x - b.radius, b.z_min),
        max: (b.x + b.radius, b.z_max),
        fill: "#9ecae1".into(),
    });
}

fn two_panels(title_top: &str, title_side: &str) -> (Panel, Panel) {
    let top = Panel {
        title: title_top.into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        equal_aspect: true,
        ..Panel::default()
    };
    let side = Panel {
        title: title_side.into(),
        x_label: "x (m)".into(),
        y_label: "z (m)".into(),
        equal_aspect: true,
        ..Panel::default()
    };
    (top, side)
}

/// Figure 2b: the three templates at the same start (+) and end (o), elementary line dashed.
fn figure_2b() -> Result<Figure> {
    let (start, end) = (scenarios::single_start(), scenarios::single_end());
    let (mut top, mut side) = two_panels("top view", "side view");
    bottle_shapes(&mut top, &mut side);
    for (i, mode) in Mode::ALL.iter().enumerate() {
        let t = scenarios::template(*mode, &start, &end)?;
        for (panel, proj) in [(&mut top, xy as fn(&[Vector3<f64>]) -> _), (&mut side, xz)] {
            let label = format!("template: {mode}");
            let line = Series::new(label, proj(&t.positions), palette(i), 2.5, Stroke::Solid);
            panel.series.push(line);
        }
    }
    for (panel, proj) in [(&mut top, xy as fn(&[Vector3<f64>]) -> _), (&mut side, xz)] {
        let line = proj(&[start, end]);
        let elementary = Series::new("elementary trajectory", line, "black", 1.5, Stroke::Dashed);
        panel.series.push(elementary);
        task_markers(panel, "", [proj(&[start]), proj(&[end])], "black");
    }
    Ok(Figure {
        title: "Figure 2b: template trajectories of the three modes (single-obstacle scene)".into(),
        panels: vec![top, side],
    })
}

/// A task's start (+) and end (○) markers, labelled `prefix` "start" and `prefix` "end".
fn task_markers(panel: &mut Panel, prefix: &str, [start, end]: [Vec<(f64, f64)>; 2], color: &str) {
    panel.markers.extend([
        Markers::new(format!("{prefix}start"), start, color, MarkerShape::Plus),
        Markers::new(format!("{prefix}end"), end, color, MarkerShape::Circle),
    ]);
}

/// Figure 6a: for each mode one configuration of the 0.4–0.6 bucket, DMP (dashed) and ours (solid)
/// beside the demonstration (grey).
fn figure_6a(
    demos: &[(Mode, Trajectory)],
    configs: &[Config],
    generated: &[Vec<Trajectory>],
) -> Figure {
    let (mut top, mut side) = two_panels("top view", "side view");
    bottle_shapes(&mut top, &mut side);
    for (i, (mode, demo)) in demos.iter().enumerate() {
        let Some(c) = configs
            .iter()
            .position(|c| c.mode == *mode && c.bucket == 2)
        else {
            continue;
        };
        let (ours, dmp) = (&generated[1][c].positions, &generated[0][c].positions);
        let task = &configs[c].task;
        for (panel, proj) in [(&mut top, xy as fn(&[Vector3<f64>]) -> _), (&mut side, xz)] {
            panel.series.extend([
                Series::new(
                    "demonstration",
                    proj(&demo.positions),
                    "#999",
                    1.2,
                    Stroke::Solid,
                ),
                Series::new(
                    format!("{mode}: ours"),
                    proj(ours),
                    palette(i),
                    2.8,
                    Stroke::Solid,
                ),
                Series::new(
                    format!("{mode}: DMP"),
                    proj(dmp),
                    palette(i),
                    1.4,
                    Stroke::Dashed,
                ),
            ]);
            let points = [proj(&[task.start]), proj(&[task.end])];
            task_markers(panel, "new ", points, &palette(i));
        }
    }
    Figure {
        title: "Figure 6a: DMP vs ours for new start/end points (offset r in 0.4-0.6)".into(),
        panels: vec![top, side],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moved_starts_and_ends_are_task_points_at_their_offset() {
        let demos: Vec<(Mode, Trajectory)> = Mode::ALL
            .iter()
            .map(|m| (*m, scenarios::demonstration(*m).unwrap()))
            .collect();
        let configs = configurations(&demos, CONFIGS_PER_BUCKET, 1);
        assert_eq!(configs.len(), 3 * BUCKETS.len() * CONFIGS_PER_BUCKET);
        for c in &configs {
            let demo = &demos.iter().find(|(m, _)| *m == c.mode).unwrap().1;
            let d = (demo.end() - demo.start()).norm();
            for (new, old) in [(c.task.start, demo.start()), (c.task.end, demo.end())] {
                assert!(is_task_point(&new) && new.z > 0.0, "{c:?}");
                assert!(((new - old).norm() - c.r * d).abs() < 1e-12, "{c:?}");
            }
        }
    }

    #[test]
    fn task_points_are_above_the_table_and_outside_the_bottle() {
        assert!(is_task_point(&Vector3::new(0.25, 0.0, 0.10)));
        assert!(
            !is_task_point(&Vector3::new(0.25, 0.0, -0.04)),
            "under the table"
        );
        assert!(
            !is_task_point(&Vector3::new(0.40, 0.01, 0.10)),
            "inside the bottle"
        );
        assert!(
            is_task_point(&Vector3::new(0.40, 0.01, 0.25)),
            "above the bottle"
        );
    }
}
