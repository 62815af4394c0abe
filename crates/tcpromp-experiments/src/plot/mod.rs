//! Minimal hand-written SVG line plots for the experiment figures (axes, ticks, labels, legend).
//!
//! Written by hand rather than with plotters: the workspace builds plotters with the SVG backend
//! only, without a font backend, and its text layout needs fonts. This module only takes plain
//! records (points, labels, colours) and never reaches into the numerical code. This file holds
//! the records a figure is made of; `svg.rs` draws them ([`Figure::to_svg`]).
//!
//! | record | what it draws |
//! |---|---|
//! | [`Figure`] | a title, [`Panel`]s side by side, one legend or one per panel |
//! | [`Panel`] | axes with ticks and labels around its [`Series`], [`Markers`], [`Rect`]s, [`Circle`]s |
//! | [`Series`] | a polyline ([`Stroke`]: solid, dashed, dotted) |
//! | [`Markers`] | point markers ([`MarkerShape`]: plus, circle, dot) |

mod svg;

/// How a series is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    /// A solid line.
    Solid,
    /// A dashed line.
    Dashed,
    /// A dotted line.
    Dotted,
}

/// A point marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerShape {
    /// A plus sign (the paper's start symbol).
    Plus,
    /// An open circle (the paper's end symbol).
    Circle,
    /// A filled dot (via-points).
    Dot,
}

/// One polyline.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text; an empty label keeps the series out of the legend.
    pub label: String,
    /// Points (x, y) in data units.
    pub points: Vec<(f64, f64)>,
    /// CSS colour.
    pub color: String,
    /// Line width, px.
    pub width: f64,
    /// Solid or dashed.
    pub stroke: Stroke,
}

/// A group of markers.
#[derive(Debug, Clone)]
pub struct Markers {
    /// Legend text; empty keeps it out of the legend.
    pub label: String,
    /// Points (x, y) in data units.
    pub points: Vec<(f64, f64)>,
    /// CSS colour.
    pub color: String,
    /// Shape.
    pub shape: MarkerShape,
}

impl Series {
    /// A polyline through `points`.
    pub fn new(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        color: impl Into<String>,
        width: f64,
        stroke: Stroke,
    ) -> Self {
        Series {
            label: label.into(),
            points,
            color: color.into(),
            width,
            stroke,
        }
    }
}

impl Markers {
    /// A `shape` marker at every point.
    pub fn new(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        color: impl Into<String>,
        shape: MarkerShape,
    ) -> Self {
        Markers {
            label: label.into(),
            points,
            color: color.into(),
            shape,
        }
    }
}

/// An axis-aligned rectangle (e.g. an obstacle seen from the side).
#[derive(Debug, Clone)]
pub struct Rect {
    /// Lower-left corner, data units.
    pub min: (f64, f64),
    /// Upper-right corner, data units.
    pub max: (f64, f64),
    /// CSS fill colour.
    pub fill: String,
}

/// A circle in data units (an obstacle seen from above; drawn round only with equal aspect).
#[derive(Debug, Clone)]
pub struct Circle {
    /// Centre.
    pub center: (f64, f64),
    /// Radius, data units.
    pub radius: f64,
    /// CSS fill colour.
    pub fill: String,
}

/// One plot panel.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// Horizontal axis label.
    pub x_label: String,
    /// Vertical axis label.
    pub y_label: String,
    /// Same scale on both axes (for spatial plots).
    pub equal_aspect: bool,
    /// Lines.
    pub series: Vec<Series>,
    /// Markers.
    pub markers: Vec<Markers>,
    /// Rectangles, drawn first.
    pub rects: Vec<Rect>,
    /// Circles, drawn first.
    pub circles: Vec<Circle>,
}

/// A figure: panels side by side and one legend below them.
#[derive(Debug, Clone, Default)]
pub struct Figure {
    /// Title at the top.
    pub title: String,
    /// Panels, left to right.
    pub panels: Vec<Panel>,
}

/// A categorical colour (Tableau 10) for index `i`.
pub fn palette(i: usize) -> String {
    const C: [&str; 10] = [
        "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
        "#bcbd22", "#17becf",
    ];
    C[i % C.len()].to_string()
}
