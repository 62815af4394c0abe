//! The report: every experiment of the paper run in one go, written as one HTML page with the
//! measured tables beside the paper's, and the figures inline.

use crate::{ExperimentOptions, ExperimentSummary, Result};
use std::fmt::Write as _;

/// The paper's published values, for the side-by-side tables (Tables 2–5 of the paper).
struct PaperTable {
    experiment: &'static str,
    title: &'static str,
    columns: &'static [&'static str],
    rows: &'static [&'static [&'static str]],
}

const PAPER: &[PaperTable] = &[
    PaperTable {
        experiment: "table2",
        title: "Table 2 — trajectory similarity (Eq. 5), 20 configurations per bucket",
        columns: &[
            "method",
            "r 0–0.2",
            "r 0.2–0.4",
            "r 0.4–0.6",
            "r 0.6–0.8",
            "r 0.8–1",
        ],
        rows: &[
            &[
                "DMPs",
                "0.9563 ± 0.1064",
                "0.8973 ± 0.1564",
                "0.7654 ± 0.1318",
                "0.6424 ± 0.1389",
                "0.5575 ± 0.2289",
            ],
            &[
                "ours",
                "0.9845 ± 0.0184",
                "0.9732 ± 0.0264",
                "0.9667 ± 0.0187",
                "0.9674 ± 0.0204",
                "0.9574 ± 0.0584",
            ],
        ],
    },
    PaperTable {
        experiment: "table3",
        title: "Table 3 — trajectory smoothness (Eq. 6)",
        columns: &[
            "method",
            "single obstacle",
            "segment I",
            "segment II",
            "segment III",
        ],
        rows: &[
            &[
                "VMPs",
                "0.1043 ± 0.0275",
                "0.1843 ± 0.0395",
                "0.2864 ± 0.0286",
                "0.3365 ± 0.0489",
            ],
            &[
                "ours",
                "0.0752 ± 0.0146",
                "0.0864 ± 0.0123",
                "0.0796 ± 0.0452",
                "0.0852 ± 0.0204",
            ],
        ],
    },
    PaperTable {
        experiment: "table4",
        title: "Table 4 — Algorithm 1 vs ref. [22], 30 configurations per scenario",
        columns: &[
            "scenario",
            "method",
            "optimised parameters",
            "time",
            "success rate",
            "range kept (distribution loss)",
        ],
        rows: &[
            &[
                "single",
                "ref. [22]",
                "665",
                "20.46 ± 4.24 s",
                "96.67 %",
                "85.46 ± 3.24 %",
            ],
            &[
                "single",
                "ours",
                "679 ± 14",
                "1.79 ± 0.20 s",
                "100 %",
                "98.74 ± 0.16 %",
            ],
            &[
                "segment I",
                "ref. [22]",
                "665",
                "1204.32 ± 48.52 s",
                "63.33 %",
                "64.72 ± 5.79 %",
            ],
            &[
                "segment I",
                "ours",
                "749 ± 56",
                "346.08 ± 86.34 s",
                "93.33 %",
                "85.48 ± 3.56 %",
            ],
            &[
                "segment II",
                "ref. [22]",
                "665",
                "1365.38 ± 49.37 s",
                "73.33 %",
                "62.62 ± 4.28 %",
            ],
            &[
                "segment II",
                "ours",
                "805 ± 70",
                "479.28 ± 65.28 s",
                "90.00 %",
                "79.49 ± 4.68 %",
            ],
            &[
                "segment III",
                "ref. [22]",
                "665",
                "864.37 ± 32.58 s",
                "80.00 %",
                "73.52 ± 5.62 %",
            ],
            &[
                "segment III",
                "ours",
                "707 ± 42",
                "273.58 ± 57.42 s",
                "96.67 %",
                "89.37 ± 3.56 %",
            ],
        ],
    },
    PaperTable {
        experiment: "table5",
        title: "Table 5 — multi-obstacle scenarios, 30 configurations per scenario (pose errors ΔP, path length L, energy efficiency η)",
        columns: &[
            "scenario",
            "method",
            "pose errors",
            "path length",
            "energy efficiency",
            "success rate",
            "offline time",
            "online time",
        ],
        rows: &[
            &[
                "hazardous",
                "stomp",
                "0.81 ± 0.19",
                "10.37 ± 1.52 m",
                "63.25 ± 5.76 %",
                "96.67 %",
                "0",
                "0.063 ± 0.023 s",
            ],
            &[
                "hazardous",
                "rrt_connect",
                "0.87 ± 0.13",
                "11.36 ± 2.34 m",
                "59.25 ± 6.38 %",
                "100 %",
                "0",
                "0.054 ± 0.068 s",
            ],
            &[
                "hazardous",
                "ours",
                "0.15 ± 0.05",
                "0.82 ± 0.03 m",
                "84.62 ± 2.34 %",
                "96.67 %",
                "304.2 ± 42.4 s",
                "0.015 ± 0.004 s",
            ],
            &[
                "infinitely_high",
                "stomp",
                "0.75 ± 0.14",
                "6.72 ± 0.96 m",
                "68.64 ± 3.28 %",
                "83.33 %",
                "0",
                "0.123 ± 0.032 s",
            ],
            &[
                "infinitely_high",
                "rrt_connect",
                "0.82 ± 0.25",
                "7.48 ± 2.31 m",
                "67.24 ± 2.48 %",
                "80.00 %",
                "0",
                "0.086 ± 0.029 s",
            ],
            &[
                "infinitely_high",
                "ours",
                "0.22 ± 0.12",
                "0.52 ± 0.04 m",
                "86.26 ± 1.34 %",
                "93.33 %",
                "2.83 ± 0.65 s",
                "0.017 ± 0.006 s",
            ],
            &[
                "varying",
                "stomp",
                "0.76 ± 0.13",
                "9.52 ± 1.46 m",
                "56.72 ± 4.38 %",
                "100 %",
                "0",
                "0.076 ± 0.024 s",
            ],
            &[
                "varying",
                "rrt_connect",
                "0.68 ± 0.25",
                "10.28 ± 2.74 m",
                "53.47 ± 2.42 %",
                "100 %",
                "0",
                "0.046 ± 0.013 s",
            ],
            &[
                "varying",
                "ours",
                "0.09 ± 0.02",
                "0.42 ± 0.02 m",
                "93.25 ± 1.59 %",
                "100 %",
                "4.96 ± 0.35 s",
                "0.012 ± 0.003 s",
            ],
        ],
    },
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn cell(v: &serde_json::Value) -> String {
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
fn json_table(rows: &[serde_json::Value]) -> String {
    let Some(first) = rows.first().and_then(|r| r.as_object()) else {
        return "<p>(no rows)</p>".into();
    };
    let cols: Vec<&String> = first.keys().collect();
    let mut h = String::from("<table><tr>");
    for c in &cols {
        let _ = write!(h, "<th>{}</th>", escape(c));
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

fn paper_table(t: &PaperTable) -> String {
    let mut h = format!(
        "<p class=\"paper\">The paper: {}</p><table class=\"paper\"><tr>",
        escape(t.title)
    );
    for c in t.columns {
        let _ = write!(h, "<th>{}</th>", escape(c));
    }
    h.push_str("</tr>");
    for r in t.rows {
        h.push_str("<tr>");
        for v in *r {
            let _ = write!(h, "<td>{}</td>", escape(v));
        }
        h.push_str("</tr>");
    }
    h.push_str("</table>");
    h
}

/// Table 5 with the paper's values and the measured ones in the same row, per (scenario,
/// method): paper | measured for ΔP, L, η, success rate, offline and online time.
fn table5_side_by_side(measured: &[serde_json::Value]) -> Option<String> {
    let paper = PAPER.iter().find(|p| p.experiment == "table5")?;
    let pm = |r: &serde_json::Value, k: &str, unit: &str, scale: f64| -> String {
        match (
            r[format!("{k}_mean")].as_f64(),
            r[format!("{k}_std")].as_f64(),
        ) {
            (Some(m), Some(s)) => format!("{:.3} ± {:.3}{unit}", m * scale, s * scale),
            _ => "— (no success)".into(),
        }
    };
    let mut h = String::from(
        "<p>Table 5, the paper's values (grey) beside the measured ones (this run), same row:</p>\
         <table><tr><th>scenario</th><th>method</th><th>n</th>",
    );
    for c in [
        "pose errors ΔP (rad)",
        "path length L",
        "energy efficiency η",
        "success rate",
        "offline time",
        "online time (mean)",
    ] {
        let _ = write!(
            h,
            "<th class=\"paper\">{0} — paper</th><th>{0} — measured</th>",
            escape(c)
        );
    }
    h.push_str("</tr>");
    for r in measured {
        let (Some(sc), Some(me)) = (r["scenario"].as_str(), r["method"].as_str()) else {
            continue;
        };
        let p = paper.rows.iter().find(|p| p[0] == sc && p[1] == me);
        let pc = |i: usize| p.map_or("—".to_string(), |p| escape(p[i]));
        let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
        let cells = [
            (pc(2), pm(r, "pose_change", "", 1.0)),
            (pc(3), pm(r, "path_length_m", " m", 1.0)),
            (pc(4), pm(r, "energy_efficiency", " %", 100.0)),
            (pc(5), format!("{:.2} %", 100.0 * f("success_rate"))),
            (pc(6), format!("{:.3} s", f("offline_time_s_mean"))),
            (pc(7), format!("{:.4} s", f("online_time_s_mean"))),
        ];
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td>",
            escape(sc),
            escape(me),
            r["n"]
        );
        for (a, b) in cells {
            let _ = write!(h, "<td class=\"paper\">{a}</td><td>{b}</td>");
        }
        h.push_str("</tr>");
    }
    h.push_str("</table>");
    Some(h)
}

/// Experiments the report runs, in order.
pub const REPORT_EXPERIMENTS: &[&str] = &["table2", "table3", "table4", "table5"];

/// Runs every experiment of [`REPORT_EXPERIMENTS`] into `opts.out_dir` and writes `report.html`.
/// An experiment that fails is shown in the report with its error, and makes the whole run fail
/// after the report is written, so a partial report is never mistaken for a complete one.
///
/// # Errors
/// The first experiment's error, after the report has been written.
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    let mut body = String::new();
    let mut files = Vec::new();
    let mut text = String::new();
    let mut first_error = None;
    for &name in REPORT_EXPERIMENTS {
        let started = std::time::Instant::now();
        let result = crate::run(name, opts);
        let secs = started.elapsed().as_secs_f64();
        let _ = write!(body, "<section><h2>{name}</h2>");
        match result {
            Ok(summary) => {
                let _ = writeln!(text, "{name}: done in {secs:.2} s");
                text.push_str(&summary.text);
                text.push('\n');
                let _ = write!(body, "<p class=\"meta\">ran in {secs:.2} s</p>");
                // Table 5 has the paper's values in the measured rows (table5_side_by_side).
                if let Some(p) = PAPER
                    .iter()
                    .find(|p| p.experiment == name && name != "table5")
                {
                    body.push_str(&paper_table(p));
                }
                let json_path = opts.out_dir.join(format!("{name}.json"));
                if let Ok(s) = std::fs::read_to_string(&json_path) {
                    if let Ok(serde_json::Value::Array(rows)) =
                        serde_json::from_str::<serde_json::Value>(&s)
                    {
                        if name == "table5" {
                            if let Some(t) = table5_side_by_side(&rows) {
                                body.push_str(&t);
                            }
                        }
                        let _ = write!(body, "<p>Measured ({name}.json):</p>{}", json_table(&rows));
                    }
                }
                let _ = write!(body, "<pre>{}</pre>", escape(&summary.text));
                for f in &summary.files {
                    if f.extension().is_some_and(|e| e == "svg") {
                        let file = f
                            .file_name()
                            .map(|n| n.to_string_lossy().to_string())
                            .unwrap_or_default();
                        let _ = write!(
                            body,
                            "<figure><img src=\"{0}\" alt=\"{0}\"><figcaption>{0}</figcaption></figure>",
                            escape(&file)
                        );
                    }
                }
                let links: Vec<String> = summary
                    .files
                    .iter()
                    .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().to_string()))
                    .map(|n| format!("<a href=\"{0}\">{0}</a>", escape(&n)))
                    .collect();
                let _ = write!(body, "<p class=\"files\">files: {}</p>", links.join(" · "));
                files.extend(summary.files);
            }
            Err(e) => {
                let _ = writeln!(text, "{name}: FAILED: {e}");
                let _ = write!(
                    body,
                    "<p class=\"error\">FAILED: {}</p>",
                    escape(&e.to_string())
                );
                first_error.get_or_insert(e);
            }
        }
        body.push_str("</section>");
    }
    let html = format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>tcpromp report</title><style>\
         body{{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}}\
         table{{border-collapse:collapse;margin:.5em 0}}td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}\
         th{{background:#eee}}table.paper td,table.paper th,td.paper,th.paper{{color:#555}}p.paper{{margin-bottom:0;color:#555}}\
         figure{{display:inline-block;margin:.5em}}img{{max-width:520px}}pre{{background:#f6f6f6;padding:.5em;overflow-x:auto}}\
         .error{{color:#b00;font-weight:bold}}.meta{{color:#777}}</style></head><body>\
         <h1>tcpromp — the paper's experiments, reproduced</h1>\
         <p>Seed {seed}{quick}. Each section shows the paper's published numbers (grey) and ours as measured by this run.</p>\
         {body}</body></html>",
        seed = opts.seed,
        quick = if opts.quick {
            ", quick version (fewer configurations)"
        } else {
            ""
        },
    );
    let path = opts.out_dir.join("report.html");
    tcpromp::io::write_atomic(&path, html.as_bytes())?;
    files.push(path);
    match first_error {
        Some(e) => Err(e),
        None => Ok(ExperimentSummary { files, text }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table5_puts_the_papers_values_in_the_measured_row() {
        let rows = vec![
            serde_json::json!({"scenario": "hazardous", "method": "ours", "pose_change_mean": 1.5,
                "pose_change_std": 0.25, "path_length_m_mean": 0.5, "path_length_m_std": 0.125,
                "energy_efficiency_mean": 0.5, "energy_efficiency_std": 0.0625,
                "success_rate": 0.5, "offline_time_s_mean": 2.0, "online_time_s_mean": 0.01, "n": 2}),
            serde_json::json!({"scenario": "varying", "method": "stomp", "pose_change_mean": null,
                "pose_change_std": null, "path_length_m_mean": null, "path_length_m_std": null,
                "energy_efficiency_mean": null, "energy_efficiency_std": null,
                "success_rate": 0.0, "offline_time_s_mean": 0.0, "online_time_s_mean": 0.2, "n": 2}),
        ];
        let h = table5_side_by_side(&rows).unwrap();
        let trs: Vec<&str> = h.split("<tr>").skip(2).collect();
        assert_eq!(trs.len(), 2);
        // Paper and measured values of ours/hazardous in one row.
        assert!(trs[0].contains("0.15 ± 0.05") && trs[0].contains("1.500 ± 0.250"));
        assert!(trs[0].contains("304.2 ± 42.4 s") && trs[0].contains("50.00 %"));
        assert!(trs[1].contains("0.76 ± 0.13") && trs[1].contains("— (no success)"));
    }
}
