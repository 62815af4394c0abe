//! The figures of `experiment adapt`: executed tool paths seen from above and from the side
//! (Figures 3c, 4d and 5) and the threshold sweep (Figure 4c).
//!
//! | figure | file | what |
//! |---|---|---|
//! | 3c | `fig3c_single_obstacle.svg` | tool paths of the executions, coloured by mode, with their via-points |
//! | 4c | `fig4c_three_obstacles_<mode>.svg` | success number of every swept grid via-point against the ground-truth result, threshold line |
//! | 4d | `fig4d_three_obstacles.svg` | tool paths coloured by segment |
//! | 5 | `fig5_<scene>.svg` | tool paths of the Figure 5 scenes, coloured by mode |

use super::ToolPath;
use crate::plot::{Circle, Figure, MarkerShape, Markers, Panel, Rect, Series, Stroke};
use tcpromp::adapt::{AdaptScene, Plan};
use tcpromp::demo::Mode;

/// The paper's Figure 3c colours: orange, purple and green for above, left and right.
fn mode_color(m: Mode) -> &'static str {
    match m {
        Mode::Above => "#ff7f0e",
        Mode::Left => "#9467bd",
        Mode::Right => "#2ca02c",
    }
}

/// The paper's Figure 4d colours for segments I, II, III.
fn segment_color(k: usize) -> &'static str {
    ["#d62728", "#2ca02c", "#bcbd22", "#1f77b4", "#8c564b"][k % 5]
}

const ROMAN: [&str; 5] = ["I", "II", "III", "IV", "V"];

/// Top (x, y) and side (x, z) views of the obstacles, with `paths` drawn by `key` (a colour and
/// a legend label per segment piece).
fn path_views(
    title: String,
    s: &AdaptScene,
    paths: &[ToolPath],
    key: &dyn Fn(usize, Mode) -> (String, String),
) -> Figure {
    let footprints = s.footprints();
    let z_top = s
        .walls
        .iter()
        .filter(|w| w.normal.z > 0.5)
        .map(|w| w.offset)
        .fold(1.0_f64, f64::min);
    let mut top = Panel {
        title: "from above".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        equal_aspect: true,
        circles: footprints
            .iter()
            .map(|c| Circle {
                center: (c.x, c.y),
                radius: c.radius,
                fill: "#c6dbef".into(),
            })
            .collect(),
        ..Panel::default()
    };
    let mut side = Panel {
        title: "from the side (obstacles clipped at the upper wall)".into(),
        x_label: "x (m)".into(),
        y_label: "z (m)".into(),
        equal_aspect: true,
        rects: footprints
            .iter()
            .map(|c| Rect {
                min: (c.x - c.radius, c.z_min.max(0.0)),
                max: (c.x + c.radius, c.z_max.min(z_top)),
                fill: "#c6dbef".into(),
            })
            .collect(),
        ..Panel::default()
    };
    let mut vias: Vec<(String, String, Vec<[f64; 3]>)> = Vec::new();
    for path in paths {
        for (k, (mode, via, points)) in path.segments.iter().enumerate() {
            let (color, label) = key(k, *mode);
            // One legend entry per label: the first series of a label carries it.
            let first = !top.series.iter().any(|x| x.label == label);
            for (panel, j) in [(&mut top, 1), (&mut side, 2)] {
                panel.series.push(Series {
                    label: if first { label.clone() } else { String::new() },
                    points: points.iter().map(|p| (p[0], p[j])).collect(),
                    color: color.clone(),
                    width: 0.8,
                    stroke: Stroke::Solid,
                });
            }
            match vias.iter_mut().find(|v| v.0 == color) {
                Some(v) => v.2.push(*via),
                None => vias.push((color.clone(), label.clone(), vec![*via])),
            }
        }
    }
    for (color, _, points) in vias {
        for (panel, j) in [(&mut top, 1), (&mut side, 2)] {
            panel.markers.push(Markers {
                label: String::new(),
                points: points.iter().map(|p| (p[0], p[j])).collect(),
                color: color.clone(),
                shape: MarkerShape::Dot,
            });
        }
    }
    for (panel, j) in [(&mut top, 1), (&mut side, 2)] {
        panel.markers.push(Markers {
            label: "start".into(),
            points: vec![(s.start.position.x, s.start.position[j])],
            color: "#000".into(),
            shape: MarkerShape::Plus,
        });
        panel.markers.push(Markers {
            label: "end".into(),
            points: vec![(s.end.position.x, s.end.position[j])],
            color: "#000".into(),
            shape: MarkerShape::Circle,
        });
    }
    Figure {
        title,
        panels: vec![top, side],
    }
}

/// Per mode, in how many of `paths` segment `k` took it.
fn mode_counts(paths: &[ToolPath], k: usize) -> [usize; 3] {
    let mut c = [0; 3];
    for p in paths {
        if let Some((m, _, _)) = p.segments.get(k) {
            c[Mode::ALL.iter().position(|x| x == m).unwrap_or(0)] += 1;
        }
    }
    c
}

/// Figure 4c for `mode`: per segment where it is usable, each swept grid via-point's success
/// number against its z, blue when the ground-truth check passed, red when not, and the
/// threshold.
fn sweep_figure(title: String, p: &Plan, mode: Mode) -> Figure {
    let mut panels = Vec::new();
    for seg in &p.segments {
        for m in seg
            .modes
            .iter()
            .filter(|m| m.excluded.is_none() && m.mode == mode)
        {
            let pts = |clear: bool| -> Vec<(f64, f64)> {
                m.sweep
                    .iter()
                    .filter(|s| s.clear == clear)
                    .map(|s| (s.via[2], s.success_number as f64))
                    .collect()
            };
            let (z_lo, z_hi) = m
                .sweep
                .iter()
                .map(|s| s.via[2])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| {
                    (a.min(z), b.max(z))
                });
            panels.push(Panel {
                title: format!(
                    "segment {}, {}: {} feature steps, threshold {}",
                    ROMAN[seg.index % 5],
                    m.mode.name(),
                    m.feature_steps.len(),
                    m.threshold
                ),
                x_label: "via-point z (m)".into(),
                y_label: "success number".into(),
                series: vec![
                    Series {
                        label: "threshold".into(),
                        points: vec![(z_lo, m.threshold as f64), (z_hi, m.threshold as f64)],
                        color: "#d62728".into(),
                        width: 1.5,
                        stroke: Stroke::Dashed,
                    },
                    // The feature-step count bounds the success number from above.
                    Series {
                        label: "feature steps".into(),
                        points: vec![
                            (z_lo, m.feature_steps.len() as f64),
                            (z_hi, m.feature_steps.len() as f64),
                        ],
                        color: "#999".into(),
                        width: 1.0,
                        stroke: Stroke::Dotted,
                    },
                ],
                markers: vec![
                    Markers {
                        label: "passes the ground-truth check".into(),
                        points: pts(true),
                        color: "#1f77b4".into(),
                        shape: MarkerShape::Dot,
                    },
                    Markers {
                        label: "fails it (or no joint solution)".into(),
                        points: pts(false),
                        color: "#d62728".into(),
                        shape: MarkerShape::Circle,
                    },
                ],
                ..Panel::default()
            });
        }
    }
    Figure { title, panels }
}

/// The figures of one scene: (file name, figure).
pub(super) fn scene_figures(
    name: &str,
    paper: &str,
    s: &AdaptScene,
    p: &Plan,
    paths: &[ToolPath],
) -> Vec<(String, Figure)> {
    let n = paths.len();
    let by_mode = |k: usize, m: Mode| {
        let c = mode_counts(paths, k)[Mode::ALL.iter().position(|x| *x == m).unwrap_or(0)];
        let seg = if p.segments.len() > 1 {
            format!("segment {}: ", ROMAN[k % 5])
        } else {
            String::new()
        };
        (
            mode_color(m).to_string(),
            format!("{seg}{} ({c} of {n})", m.name()),
        )
    };
    match name {
        "single_obstacle" => vec![(
            "fig3c_single_obstacle.svg".into(),
            path_views(
                format!(
                    "Fig. 3c ({paper}): {n} successful executions, modes sampled uniformly; dots: sampled via-points"
                ),
                s,
                paths,
                &by_mode,
            ),
        )],
        "three_obstacles" => {
            // Figure 4c, one figure per mode usable in some segment (the paper's scene allows
            // only `right`; ours also plans `above` where it is reachable).
            let mut figs: Vec<(String, Figure)> = Mode::ALL
                .iter()
                .filter(|m| {
                    p.segments
                        .iter()
                        .any(|s| s.modes.iter().any(|x| x.mode == **m && x.excluded.is_none()))
                })
                .map(|&m| {
                    (
                        format!("fig4c_three_obstacles_{}.svg", m.name()),
                        sweep_figure(
                            format!(
                                "Fig. 4c, mode {}: threshold determination — success number of each swept grid via-point and its ground-truth result",
                                m.name()
                            ),
                            p,
                            m,
                        ),
                    )
                })
                .collect();
            figs.push((
                "fig4d_three_obstacles.svg".into(),
                path_views(
                    format!("Fig. 4d: {n} successful executions, coloured by segment; dots: sampled via-points"),
                    s,
                    paths,
                    &|k, m| {
                        let c = mode_counts(paths, k)
                            [Mode::ALL.iter().position(|x| *x == m).unwrap_or(0)];
                        (
                            segment_color(k).to_string(),
                            format!("segment {} {} ({c} of {n})", ROMAN[k % 5], m.name()),
                        )
                    },
                ),
            ));
            figs
        }
        other => vec![(
            format!("fig5_{other}.svg"),
            path_views(
                format!(
                    "Fig. 5 ({paper}), {other}: {n} successful executions, modes sampled uniformly"
                ),
                s,
                paths,
                &by_mode,
            ),
        )],
    }
}
