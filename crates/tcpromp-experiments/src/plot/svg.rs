//! Drawing a [`Figure`] as SVG: the data ranges and "nice" ticks of each panel, the legends, and
//! the elements (paths, markers, rectangles, circles, text), in pixels.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | W × H | `PANEL_W`, `PANEL_H` | one panel's size (px), margins included |
//! | m_l, m_r, m_t, m_b | `MARGIN_L`, `MARGIN_R`, `MARGIN_T`, `MARGIN_B` | the plot area's margins inside a panel (px) |
//! | h_row | `LEGEND_ROW` | height of one legend row (px) |
//! | Δ | `tick_step` | the tick step: 1, 2 or 5 × 10^k, about five ticks a span |

use super::{Figure, MarkerShape, Panel, Stroke};
use std::fmt::Write;

const PANEL_W: f64 = 420.0;
const PANEL_H: f64 = 350.0;
const MARGIN_L: f64 = 62.0;
const MARGIN_R: f64 = 18.0;
const MARGIN_T: f64 = 58.0;
const MARGIN_B: f64 = 48.0;
const LEGEND_ROW: f64 = 18.0;

fn dash_attribute(stroke: Stroke) -> &'static str {
    match stroke {
        Stroke::Solid => "",
        Stroke::Dashed => r#" stroke-dasharray="6,4""#,
        Stroke::Dotted => r#" stroke-dasharray="1.5,3" stroke-linecap="round""#,
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A "nice" tick step for a span (1, 2 or 5 × 10^k, about 5 ticks).
fn tick_step(span: f64) -> f64 {
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let r = raw / mag;
    let nice = if r < 1.5 {
        1.0
    } else if r < 3.5 {
        2.0
    } else if r < 7.5 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for s in &panel.series {
        xs.extend(s.points.iter().map(|p| p.0));
        ys.extend(s.points.iter().map(|p| p.1));
    }
    for m in &panel.markers {
        xs.extend(m.points.iter().map(|p| p.0));
        ys.extend(m.points.iter().map(|p| p.1));
    }
    for r in &panel.rects {
        xs.extend([r.min.0, r.max.0]);
        ys.extend([r.min.1, r.max.1]);
    }
    for c in &panel.circles {
        xs.extend([c.center.0 - c.radius, c.center.0 + c.radius]);
        ys.extend([c.center.1 - c.radius, c.center.1 + c.radius]);
    }
    let finite = |v: &Vec<f64>| {
        let lo = v
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(f64::INFINITY, f64::min);
        let hi = v
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && hi.is_finite() {
            (lo, hi)
        } else {
            (0.0, 1.0)
        }
    };
    let pad = |(lo, hi): (f64, f64)| {
        let span = (hi - lo).max(1e-9);
        (lo - 0.06 * span, hi + 0.06 * span)
    };
    (pad(finite(&xs)), pad(finite(&ys)))
}

type LegendItem = (String, String, Option<Stroke>, Option<MarkerShape>);

/// The labelled series and markers of `panels`, each label once, in drawing order.
fn legend_items<'a>(panels: impl IntoIterator<Item = &'a Panel>) -> Vec<LegendItem> {
    let mut items: Vec<LegendItem> = Vec::new();
    for p in panels {
        for s in &p.series {
            if !s.label.is_empty() && !items.iter().any(|i| i.0 == s.label) {
                items.push((s.label.clone(), s.color.clone(), Some(s.stroke), None));
            }
        }
        for m in &p.markers {
            if !m.label.is_empty() && !items.iter().any(|i| i.0 == m.label) {
                items.push((m.label.clone(), m.color.clone(), None, Some(m.shape)));
            }
        }
    }
    items
}

/// Rough width of `text` in a sans-serif font of `size` px (average glyph 0.6 em): enough to
/// keep a title inside the figure.
fn text_width(text: &str, size: f64) -> f64 {
    0.6 * size * text.chars().count() as f64
}

fn draw_legend(
    svg: &mut String,
    items: &[LegendItem],
    left: f64,
    top: f64,
    col_w: f64,
    per_row: usize,
) {
    for (i, (label, color, stroke, shape)) in items.iter().enumerate() {
        let x = left + col_w * (i % per_row) as f64;
        let y = top + LEGEND_ROW * (i / per_row) as f64;
        if let Some(s) = stroke {
            let dash = dash_attribute(*s);
            let _ = writeln!(
                svg,
                r#"<line x1="{x}" y1="{y}" x2="{}" y2="{y}" stroke="{color}" stroke-width="2.5"{dash}/>"#,
                x + 26.0
            );
        }
        if let Some(m) = shape {
            marker(svg, *m, x + 13.0, y, color);
        }
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="{}" font-size="12">{}</text>"#,
            x + 32.0,
            y + 4.0,
            escape(label)
        );
    }
}

impl Figure {
    /// The figure as an SVG document. When every panel with labels shows the same labelled
    /// series, one legend spans the figure; otherwise each panel has its own legend beneath it, listing only
    /// what that panel draws. A title wider than the figure is set in a smaller font.
    pub fn to_svg(&self) -> String {
        let shared = legend_items(&self.panels);
        let per_panel: Vec<Vec<LegendItem>> =
            self.panels.iter().map(|p| legend_items([p])).collect();
        let same = |a: &[LegendItem], b: &[LegendItem]| {
            a.len() == b.len() && a.iter().all(|i| b.iter().any(|j| j.0 == i.0))
        };
        // A panel without labelled items (it repeats another's series unlabelled) does not count.
        let one_legend = per_panel
            .iter()
            .all(|items| items.is_empty() || same(items, &shared));
        let (per_row, legend_rows) = if one_legend {
            (4usize, shared.len().div_ceil(4))
        } else {
            let rows = per_panel
                .iter()
                .map(|i| i.len().div_ceil(2))
                .max()
                .unwrap_or(0);
            (2usize, rows)
        };
        let width = PANEL_W * self.panels.len().max(1) as f64;
        let height = PANEL_H + 28.0 + LEGEND_ROW * legend_rows as f64 + 10.0;
        let mut svg = String::new();
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif">"#
        );
        let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let available = width - 24.0;
        let title_size = (16.0 * available / text_width(&self.title, 16.0)).clamp(9.0, 16.0);
        let fit = if text_width(&self.title, title_size) > available {
            format!(r#" textLength="{available}" lengthAdjust="spacingAndGlyphs""#)
        } else {
            String::new()
        };
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="22" font-size="{title_size:.1}" text-anchor="middle" font-weight="bold"{fit}>{}</text>"#,
            width / 2.0,
            escape(&self.title)
        );
        for (k, panel) in self.panels.iter().enumerate() {
            draw_panel(&mut svg, panel, k as f64 * PANEL_W);
        }
        let legend_top = PANEL_H + 20.0;
        if one_legend {
            draw_legend(
                &mut svg,
                &shared,
                20.0,
                legend_top,
                width / per_row as f64,
                per_row,
            );
        } else {
            for (k, items) in per_panel.iter().enumerate() {
                let left = k as f64 * PANEL_W + 20.0;
                draw_legend(
                    &mut svg,
                    items,
                    left,
                    legend_top,
                    (PANEL_W - 20.0) / 2.0,
                    per_row,
                );
            }
        }
        svg.push_str("</svg>\n");
        svg
    }
}

fn marker(svg: &mut String, shape: MarkerShape, x: f64, y: f64, color: &str) {
    let _ = match shape {
        MarkerShape::Plus => writeln!(
            svg,
            r#"<path d="M{} {y}H{}M{x} {}V{}" stroke="{color}" stroke-width="2.5"/>"#,
            x - 6.0,
            x + 6.0,
            y - 6.0,
            y + 6.0
        ),
        MarkerShape::Circle => writeln!(
            svg,
            r#"<circle cx="{x}" cy="{y}" r="5" fill="none" stroke="{color}" stroke-width="2"/>"#
        ),
        MarkerShape::Dot => writeln!(svg, r#"<circle cx="{x}" cy="{y}" r="3.2" fill="{color}"/>"#),
    };
}

fn draw_panel(svg: &mut String, panel: &Panel, left: f64) {
    let (x0, y0) = (left + MARGIN_L, MARGIN_T);
    let (w, h) = (PANEL_W - MARGIN_L - MARGIN_R, PANEL_H - MARGIN_T - MARGIN_B);
    let ((mut xl, mut xh), (mut yl, mut yh)) = data_range(panel);
    if panel.equal_aspect {
        let sx = (xh - xl) / w;
        let sy = (yh - yl) / h;
        if sx > sy {
            let c = (yl + yh) / 2.0;
            yl = c - sx * h / 2.0;
            yh = c + sx * h / 2.0;
        } else {
            let c = (xl + xh) / 2.0;
            xl = c - sy * w / 2.0;
            xh = c + sy * w / 2.0;
        }
    }
    let px = |x: f64| x0 + (x - xl) / (xh - xl) * w;
    let py = |y: f64| y0 + h - (y - yl) / (yh - yl) * h;
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="{}" font-size="13" text-anchor="middle">{}</text>"#,
        x0 + w / 2.0,
        y0 - 6.0,
        escape(&panel.title)
    );
    let _ = writeln!(
        svg,
        r#"<clipPath id="clip{left}"><rect x="{x0}" y="{y0}" width="{w}" height="{h}"/></clipPath>"#
    );
    let _ = writeln!(
        svg,
        r##"<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#333"/>"##
    );
    for (lo, hi, horizontal) in [(xl, xh, true), (yl, yh, false)] {
        let step = tick_step(hi - lo);
        let mut v = (lo / step).ceil() * step;
        while v <= hi + 1e-12 {
            // A tick at zero may come out as a tiny negative number: label it "0", not "-0".
            let shown = if v.abs() < step * 1e-6 { 0.0 } else { v };
            let label = format!("{:.*}", (-step.log10().floor()).max(0.0) as usize, shown);
            if horizontal {
                let x = px(v);
                let _ = writeln!(
                    svg,
                    r##"<line x1="{x}" y1="{y0}" x2="{x}" y2="{}" stroke="#ddd"/>"##,
                    y0 + h
                );
                let _ = writeln!(
                    svg,
                    r#"<text x="{x}" y="{}" font-size="11" text-anchor="middle">{label}</text>"#,
                    y0 + h + 14.0
                );
            } else {
                let y = py(v);
                let _ = writeln!(
                    svg,
                    r##"<line x1="{x0}" y1="{y}" x2="{}" y2="{y}" stroke="#ddd"/>"##,
                    x0 + w
                );
                let _ = writeln!(
                    svg,
                    r#"<text x="{}" y="{}" font-size="11" text-anchor="end">{label}</text>"#,
                    x0 - 4.0,
                    y + 4.0
                );
            }
            v += step;
        }
    }
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="{}" font-size="12" text-anchor="middle">{}</text>"#,
        x0 + w / 2.0,
        y0 + h + 32.0,
        escape(&panel.x_label)
    );
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="{}" font-size="12" text-anchor="middle" transform="rotate(-90 {} {})">{}</text>"#,
        left + 16.0,
        y0 + h / 2.0,
        left + 16.0,
        y0 + h / 2.0,
        escape(&panel.y_label)
    );
    let _ = writeln!(svg, r#"<g clip-path="url(#clip{left})">"#);
    // A half-transparent filled shape: the element and its four geometry attributes.
    let mut filled = |tag: &str, names: [&str; 4], values: [f64; 4], fill: &str| {
        let _ = write!(svg, "<{tag}");
        for (n, v) in names.iter().zip(values) {
            let _ = write!(svg, r#" {n}="{v}""#);
        }
        let _ = writeln!(svg, r#" fill="{fill}" opacity="0.5"/>"#);
    };
    for r in &panel.rects {
        let (x, y) = (px(r.min.0), py(r.max.1));
        let size = [px(r.max.0) - x, py(r.min.1) - y];
        filled(
            "rect",
            ["x", "y", "width", "height"],
            [x, y, size[0], size[1]],
            &r.fill,
        );
    }
    for c in &panel.circles {
        let (x, y) = (px(c.center.0), py(c.center.1));
        let radii = [
            (px(c.center.0 + c.radius) - x).abs(),
            (py(c.center.1 + c.radius) - y).abs(),
        ];
        filled(
            "ellipse",
            ["cx", "cy", "rx", "ry"],
            [x, y, radii[0], radii[1]],
            &c.fill,
        );
    }
    for s in &panel.series {
        let mut d = String::new();
        for (i, (x, y)) in s.points.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.2} {:.2}",
                if i == 0 { "M" } else { "L" },
                px(*x),
                py(*y)
            );
        }
        let dash = dash_attribute(s.stroke);
        let _ = writeln!(
            svg,
            r#"<path d="{d}" fill="none" stroke="{}" stroke-width="{}"{dash}/>"#,
            s.color, s.width
        );
    }
    for m in &panel.markers {
        for (x, y) in &m.points {
            marker(svg, m.shape, px(*x), py(*y), &m.color);
        }
    }
    svg.push_str("</g>\n");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plot::{Series, palette};

    #[test]
    fn svg_has_axes_labels_and_legend() {
        let fig = Figure {
            title: "t".into(),
            panels: vec![Panel {
                title: "p".into(),
                x_label: "x (m)".into(),
                y_label: "z (m)".into(),
                equal_aspect: true,
                series: vec![Series {
                    label: "ours".into(),
                    points: vec![(0.0, 0.0), (1.0, 0.5)],
                    color: palette(0),
                    width: 2.0,
                    stroke: Stroke::Solid,
                }],
                ..Panel::default()
            }],
        };
        let svg = fig.to_svg();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        for needle in ["x (m)", "z (m)", ">ours<", "<path"] {
            assert!(svg.contains(needle), "missing {needle}");
        }
        assert!((tick_step(1.0) - 0.2).abs() < 1e-12);
    }

    fn panel_with(labels: &[&str]) -> Panel {
        Panel {
            title: "p".into(),
            series: labels
                .iter()
                .map(|l| Series {
                    label: (*l).into(),
                    points: vec![(0.0, 0.0), (1.0, 1.0)],
                    color: "red".into(),
                    width: 1.0,
                    stroke: Stroke::Solid,
                })
                .collect(),
            ..Panel::default()
        }
    }

    /// The x coordinate of the legend text `label`.
    fn legend_x(svg: &str, label: &str) -> f64 {
        let end = svg.find(&format!(">{label}</text>")).unwrap();
        let start = svg[..end].rfind("<text x=\"").unwrap() + 9;
        svg[start..start + svg[start..].find('"').unwrap()]
            .parse()
            .unwrap()
    }

    #[test]
    fn panels_with_different_series_get_their_own_legends() {
        let fig = Figure {
            title: "t".into(),
            panels: vec![panel_with(&["a", "b"]), panel_with(&["c"])],
        };
        let svg = fig.to_svg();
        assert!(legend_x(&svg, "a") < PANEL_W && legend_x(&svg, "b") < PANEL_W);
        assert!(legend_x(&svg, "c") > PANEL_W && legend_x(&svg, "c") < 2.0 * PANEL_W);
        // The same series in every panel: one legend across the figure.
        let fig = Figure {
            title: "t".into(),
            panels: vec![panel_with(&["a", "b"]), panel_with(&["b", "a"])],
        };
        let svg = fig.to_svg();
        assert_eq!(svg.matches(">a</text>").count(), 1);
        // A panel without labels does not split the legend.
        let fig = Figure {
            title: "t".into(),
            panels: vec![panel_with(&["a", "b", "c", "d"]), panel_with(&[""])],
        };
        let svg = fig.to_svg();
        assert!(
            legend_x(&svg, "d") > PANEL_W,
            "one legend, 4 per row across both panels"
        );
    }

    #[test]
    fn a_long_title_is_fitted_into_the_figure() {
        let title = "x".repeat(200);
        let svg = Figure {
            title: title.clone(),
            panels: vec![panel_with(&["a"])],
        }
        .to_svg();
        let line = svg.lines().find(|l| l.contains(&title)).unwrap();
        assert!(line.contains("textLength=\"396\""), "{line}");
        let short = Figure {
            title: "short".into(),
            panels: vec![panel_with(&["a"])],
        }
        .to_svg();
        assert!(short.contains("font-size=\"16.0\"") && !short.contains("textLength"));
    }
}
