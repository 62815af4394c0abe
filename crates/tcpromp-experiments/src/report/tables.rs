//! The report's tables: HTML escaping, the raw JSON table and the side-by-side tables (the
//! paper's values beside ours).

use super::paper::PAPER;
use std::fmt::Write as _;

pub(super) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

pub(super) fn cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() && f != 0.0 && f.abs() < 0.01 => format!("{f:.4e}"),
            Some(f) if n.is_f64() => format!("{f:.4}"),
            _ => n.to_string(),
        },
        serde_json::Value::String(s) => escape(s),
        serde_json::Value::Null => "—".into(),
        other => escape(&other.to_string()),
    }
}

/// Renders a JSON array of flat objects as an HTML table (columns in the first row's order).
pub(super) fn json_table(rows: &[serde_json::Value]) -> String {
    let Some(first) = rows.first().and_then(|r| r.as_object()) else {
        return "<p>(no rows)</p>".into();
    };
    let cols: Vec<&String> = first.keys().collect();
    let mut h = String::from("<table class=\"raw\"><tr>");
    for c in &cols {
        // Break the snake_case field names at their underscores, so wide tables wrap.
        let _ = write!(h, "<th>{}</th>", escape(c).replace('_', "_<wbr>"));
    }
    h.push_str("</tr>");
    for r in rows {
        h.push_str("<tr>");
        for c in &cols {
            let _ = write!(
                h,
                "<td>{}</td>",
                r.get(c.as_str()).map(cell).unwrap_or_default()
            );
        }
        h.push_str("</tr>");
    }
    h.push_str("</table>");
    h
}

/// How a key of our JSON rows reads in the report.
pub(super) fn display_name(key: &str) -> &str {
    match key {
        "dmp" => "DMPs",
        "vmp" => "VMPs",
        "cpromp" => "ref. [22]",
        "stomp" => "STOMP",
        "rrt_connect" => "RRT-Connect",
        "single" => "single obstacle",
        "segment_1" => "segment I",
        "segment_2" => "segment II",
        "segment_3" => "segment III",
        "infinitely_high" => "infinitely high",
        other => other,
    }
}

/// One quantity of a side-by-side table: its heading (words and unit), the index of the paper's
/// value in a [`PaperTable`] row, and how the measured value is read from one of our JSON rows.
///
/// [`PaperTable`]: super::paper::PaperTable
struct Quantity {
    heading: &'static str,
    paper: usize,
    read: Read,
}

/// How a measured value is read from one of our JSON rows.
#[derive(Clone, Copy)]
enum Read {
    /// [`mean_std`] of the fields (mean, std; "" for none), times the scale, with the digits.
    MeanStd(&'static str, &'static str, f64, usize),
    /// [`percent`] of the field.
    Percent(&'static str),
    /// Table 4's Algorithm-2 success rate and its number of executions (absent for ref. \[22\]).
    Alg2Success,
}

impl Read {
    fn measured(self, r: &serde_json::Value) -> String {
        match self {
            Read::MeanStd(mean, std, scale, digits) => mean_std(r, mean, std, scale, digits),
            Read::Percent(key) => percent(r, key),
            Read::Alg2Success => match r["alg2_success_rate"].as_f64() {
                Some(v) => format!("{:.2} ({} executions)", 100.0 * v, r["alg2_executions"]),
                None => "— (not run for ref. [22])".into(),
            },
        }
    }
}

/// "mean ± std" of the JSON fields `{key}_mean` / `{key}_std`, times `scale`, with `digits`.
fn mean_std(r: &serde_json::Value, mean: &str, std: &str, scale: f64, digits: usize) -> String {
    match (r[mean].as_f64(), r[std].as_f64()) {
        (Some(m), Some(s)) => format!("{:.digits$} ± {:.digits$}", m * scale, s * scale),
        (Some(m), None) => format!("{:.digits$}", m * scale),
        _ => "— (no success)".into(),
    }
}

fn percent(r: &serde_json::Value, key: &str) -> String {
    r[key]
        .as_f64()
        .map_or("—".into(), |v| format!("{:.2}", 100.0 * v))
}

const fn q(heading: &'static str, paper: usize, read: Read) -> Quantity {
    Quantity {
        heading,
        paper,
        read,
    }
}

use Read::{Alg2Success, MeanStd, Percent};

/// The quantities of each table, in the paper's column order: (heading, index of the paper's
/// value, how ours is read).
#[rustfmt::skip]
const TABLE2: &[Quantity] = &[
    q("similarity to the demonstration (Eq. 5; 1 = same shape)", 2, MeanStd("similarity_mean", "similarity_std", 1.0, 4)),
];
#[rustfmt::skip]
const TABLE3: &[Quantity] = &[
    q("smoothness (Eq. 6; 0 = smoothest)", 2, MeanStd("smoothness_mean", "smoothness_std", 1.0, 4)),
];
#[rustfmt::skip]
const TABLE4: &[Quantity] = &[
    q("optimised parameters (count)", 2, MeanStd("optimized_parameters", "optimized_parameters_std", 1.0, 0)),
    q("optimisation time (s)", 3, MeanStd("optimization_time_s_mean", "optimization_time_s_std", 1.0, 3)),
    q("success rate, Algorithm 2 executions (%; the paper's measure; each through the ground-truth check)", 4, Alg2Success),
    q("success rate, sampled from the optimised ProMP (%; clear by the ground-truth check)", 4, Percent("success_rate")),
    q("range kept (%; the paper's \"distribution loss\")", 5, MeanStd("range_kept_mean", "range_kept_std", 100.0, 2)),
];
#[rustfmt::skip]
const TABLE5: &[Quantity] = &[
    q("pose errors ΔP (rad)", 2, MeanStd("pose_change_mean", "pose_change_std", 1.0, 3)),
    q("tool path length L (m)", 3, MeanStd("path_length_m_mean", "path_length_m_std", 1.0, 3)),
    q("energy efficiency η (%)", 4, MeanStd("energy_efficiency_mean", "energy_efficiency_std", 100.0, 2)),
    q("success rate (%; clear by the ground-truth check)", 5, Percent("success_rate")),
    q("offline time (s, mean)", 6, MeanStd("offline_time_s_mean", "", 1.0, 3)),
    q("online time (s, mean)", 7, MeanStd("online_time_s_mean", "", 1.0, 4)),
];

/// The key column's heading and the quantities of `experiment`'s table.
fn quantities(experiment: &str) -> (&'static str, &'static [Quantity]) {
    match experiment {
        "table2" => (
            "offset r of the new start and end (× start–end distance)",
            TABLE2,
        ),
        "table3" => ("scenario", TABLE3),
        "table4" => ("scenario", TABLE4),
        "table5" => ("scenario", TABLE5),
        _ => ("", &[]),
    }
}

/// A table with the paper's values (grey) and the measured ones side by side in the same row,
/// one row per (key, method) of `measured`, for the experiments of [`PAPER`]; `None` for others.
pub(super) fn side_by_side(experiment: &str, measured: &[serde_json::Value]) -> Option<String> {
    let paper = PAPER.iter().find(|p| p.experiment == experiment)?;
    let (key_heading, quantities) = quantities(experiment);
    let mut h = format!(
        "<p class=\"cite\">Grey: {}. Black: this run.</p><table class=\"side\"><tr><th rowspan=\"2\">{}</th>\
         <th rowspan=\"2\">method</th>",
        escape(paper.title),
        escape(key_heading)
    );
    for q in quantities {
        let _ = write!(h, "<th colspan=\"2\">{}</th>", escape(q.heading));
    }
    h.push_str("<th rowspan=\"2\">n (this run)</th></tr><tr>");
    for _ in quantities {
        h.push_str("<th class=\"paper\">paper</th><th>ours</th>");
    }
    h.push_str("</tr>");
    for r in measured {
        let key = r["scenario"].as_str().or_else(|| r["bucket"].as_str());
        let (Some(key), Some(method)) = (key, r["method"].as_str()) else {
            continue;
        };
        let row = paper.rows.iter().find(|p| p[0] == key && p[1] == method);
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td>",
            escape(display_name(key)),
            escape(display_name(method))
        );
        for q in quantities {
            let paper_value = row
                .and_then(|p| p.get(q.paper))
                .map_or("—".to_string(), |v| escape(v));
            let _ = write!(
                h,
                "<td class=\"paper\">{paper_value}</td><td>{}</td>",
                escape(&q.read.measured(r))
            );
        }
        let _ = write!(h, "<td>{}</td></tr>", r["n"]);
    }
    h.push_str("</table>");
    Some(h)
}
