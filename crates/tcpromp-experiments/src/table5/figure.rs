//! Figure 7b: the tool paths of one case, top and side views.

use super::*;

/// The colour of a method in Figure 7b (the paper: ours red, RRT-Connect yellow, STOMP green).
fn method_color(method: &str) -> String {
    match method {
        "ours" => "#d62728".into(),
        "rrt_connect" => "#e6b400".into(),
        "stomp" => "#2ca02c".into(),
        _ => "#7f7f7f".into(),
    }
}

/// Figure 7b: the tool paths of every method on `case`, top view (x–y) and side view (x–z),
/// obstacles as their enclosing cylinders, each path labelled with its mode and verdict.
pub fn figure_7b(case: &Table5Case, trials: &[Trial]) -> Figure {
    let mine: Vec<&Trial> = trials
        .iter()
        .filter(|t| t.scenario == case.scenario && t.configuration == case.configuration)
        .filter(|t| !t.tool_path.is_empty())
        .collect();
    let z_top = mine
        .iter()
        .flat_map(|t| t.tool_path.iter().map(|p| p.z))
        .fold(0.0f64, f64::max)
        + 0.1;
    let grey = "#c8c8c8".to_string();
    let feet: Vec<Cylinder> = case.problem.obstacles.iter().map(footprint).collect();
    let mut top = Panel {
        title: "top view".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        equal_aspect: true,
        ..Panel::default()
    };
    let mut side = Panel {
        title: "side view".into(),
        x_label: "x (m)".into(),
        y_label: "z (m)".into(),
        equal_aspect: true,
        ..Panel::default()
    };
    for c in &feet {
        top.circles.push(Circle {
            center: (c.x, c.y),
            radius: c.radius,
            fill: grey.clone(),
        });
        side.rects.push(Rect {
            min: (c.x - c.radius, c.z_min.max(0.0)),
            max: (c.x + c.radius, c.z_max.min(z_top)),
            fill: grey.clone(),
        });
    }
    for t in &mine {
        let label = format!(
            "{} ({}, {})",
            t.method,
            t.mode.map_or("—", PassMode::name),
            if t.success {
                "clear"
            } else {
                "rejected by the check"
            }
        );
        let stroke = if t.success {
            Stroke::Solid
        } else {
            Stroke::Dashed
        };
        let series = |points: Vec<(f64, f64)>, label: String| Series {
            label,
            points,
            color: method_color(&t.method),
            width: 2.0,
            stroke,
        };
        top.series.push(series(
            t.tool_path.iter().map(|p| (p.x, p.y)).collect(),
            label,
        ));
        side.series.push(series(
            t.tool_path.iter().map(|p| (p.x, p.z)).collect(),
            String::new(),
        ));
    }
    let (s, g) = (case.problem.start_position, case.problem.goal_position);
    for (panel, a, b) in [
        (&mut top, (s.x, s.y), (g.x, g.y)),
        (&mut side, (s.x, s.z), (g.x, g.z)),
    ] {
        panel.markers.push(Markers {
            label: String::new(),
            points: vec![a],
            color: "#000000".into(),
            shape: MarkerShape::Plus,
        });
        panel.markers.push(Markers {
            label: String::new(),
            points: vec![b],
            color: "#000000".into(),
            shape: MarkerShape::Circle,
        });
    }
    Figure {
        title: format!(
            "Fig. 7b: {} configuration {} — tool paths (ours red, RRT-Connect yellow, STOMP green)",
            case.scenario, case.configuration
        ),
        panels: vec![top, side],
    }
}
