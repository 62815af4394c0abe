//! The report: every experiment of the paper run in one go, written as one HTML page with the
//! measured tables beside the paper's, and the figures inline.

use crate::{ExperimentOptions, ExperimentSummary, Result};
use std::fmt::Write as _;

/// The paper's published values of one table, for the side-by-side tables: one row per
/// (key, method), keys and methods spelled as in our JSON rows, then the values in the order of
/// the table's value columns.
struct PaperTable {
    experiment: &'static str,
    /// Where in the paper, and what the table holds.
    title: &'static str,
    rows: &'static [&'static [&'static str]],
}

const PAPER: &[PaperTable] = &[
    PaperTable {
        experiment: "table2",
        title: "the paper's Table 2 (§4.3.1): trajectory similarity, DMPs vs ours, 20 configurations per offset bucket",
        rows: &[
            &["0.0-0.2", "dmp", "0.9563 ± 0.1064"],
            &["0.2-0.4", "dmp", "0.8973 ± 0.1564"],
            &["0.4-0.6", "dmp", "0.7654 ± 0.1318"],
            &["0.6-0.8", "dmp", "0.6424 ± 0.1389"],
            &["0.8-1.0", "dmp", "0.5575 ± 0.2289"],
            &["0.0-0.2", "ours", "0.9845 ± 0.0184"],
            &["0.2-0.4", "ours", "0.9732 ± 0.0264"],
            &["0.4-0.6", "ours", "0.9667 ± 0.0187"],
            &["0.6-0.8", "ours", "0.9674 ± 0.0204"],
            &["0.8-1.0", "ours", "0.9574 ± 0.0584"],
        ],
    },
    PaperTable {
        experiment: "table3",
        title: "the paper's Table 3 (§4.3.1): trajectory smoothness, VMPs vs ours",
        rows: &[
            &["single", "vmp", "0.1043 ± 0.0275"],
            &["segment_1", "vmp", "0.1843 ± 0.0395"],
            &["segment_2", "vmp", "0.2864 ± 0.0286"],
            &["segment_3", "vmp", "0.3365 ± 0.0489"],
            &["single", "ours", "0.0752 ± 0.0146"],
            &["segment_1", "ours", "0.0864 ± 0.0123"],
            &["segment_2", "ours", "0.0796 ± 0.0452"],
            &["segment_3", "ours", "0.0852 ± 0.0204"],
        ],
    },
    PaperTable {
        experiment: "table4",
        title: "the paper's Table 4 (§4.3.2 (1)): Algorithm 1 vs ref. [22], 30 configurations per scenario",
        rows: &[
            &[
                "single",
                "cpromp",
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
                "segment_1",
                "cpromp",
                "665",
                "1204.32 ± 48.52 s",
                "63.33 %",
                "64.72 ± 5.79 %",
            ],
            &[
                "segment_1",
                "ours",
                "749 ± 56",
                "346.08 ± 86.34 s",
                "93.33 %",
                "85.48 ± 3.56 %",
            ],
            &[
                "segment_2",
                "cpromp",
                "665",
                "1365.38 ± 49.37 s",
                "73.33 %",
                "62.62 ± 4.28 %",
            ],
            &[
                "segment_2",
                "ours",
                "805 ± 70",
                "479.28 ± 65.28 s",
                "90.00 %",
                "79.49 ± 4.68 %",
            ],
            &[
                "segment_3",
                "cpromp",
                "665",
                "864.37 ± 32.58 s",
                "80.00 %",
                "73.52 ± 5.62 %",
            ],
            &[
                "segment_3",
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
        title: "the paper's Table 5 (§4.3.2 (2)): Algorithm 2 vs STOMP and RRT-Connect, 30 configurations per scenario",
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
        .replace('"', "&quot;")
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
fn display_name(key: &str) -> &str {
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
struct Quantity {
    heading: &'static str,
    paper: usize,
    measured: fn(&serde_json::Value) -> String,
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

/// The quantities of each table, in the paper's column order.
fn quantities(experiment: &str) -> (&'static str, &'static [Quantity]) {
    match experiment {
        "table2" => (
            "offset r of the new start and end (× start–end distance)",
            &[Quantity {
                heading: "similarity to the demonstration (Eq. 5; 1 = same shape)",
                paper: 2,
                measured: |r| mean_std(r, "similarity_mean", "similarity_std", 1.0, 4),
            }],
        ),
        "table3" => (
            "scenario",
            &[Quantity {
                heading: "smoothness (Eq. 6; 0 = smoothest)",
                paper: 2,
                measured: |r| mean_std(r, "smoothness_mean", "smoothness_std", 1.0, 4),
            }],
        ),
        "table4" => (
            "scenario",
            &[
                Quantity {
                    heading: "optimised parameters (count)",
                    paper: 2,
                    measured: |r| {
                        mean_std(
                            r,
                            "optimized_parameters",
                            "optimized_parameters_std",
                            1.0,
                            0,
                        )
                    },
                },
                Quantity {
                    heading: "optimisation time (s)",
                    paper: 3,
                    measured: |r| {
                        mean_std(
                            r,
                            "optimization_time_s_mean",
                            "optimization_time_s_std",
                            1.0,
                            3,
                        )
                    },
                },
                Quantity {
                    heading: "success rate (%; sampled trajectories clear by the ground-truth check)",
                    paper: 4,
                    measured: |r| percent(r, "success_rate"),
                },
                Quantity {
                    heading: "range kept (%; the paper's \"distribution loss\")",
                    paper: 5,
                    measured: |r| mean_std(r, "range_kept_mean", "range_kept_std", 100.0, 2),
                },
            ],
        ),
        "table5" => (
            "scenario",
            &[
                Quantity {
                    heading: "pose errors ΔP (rad)",
                    paper: 2,
                    measured: |r| mean_std(r, "pose_change_mean", "pose_change_std", 1.0, 3),
                },
                Quantity {
                    heading: "tool path length L (m)",
                    paper: 3,
                    measured: |r| mean_std(r, "path_length_m_mean", "path_length_m_std", 1.0, 3),
                },
                Quantity {
                    heading: "energy efficiency η (%)",
                    paper: 4,
                    measured: |r| {
                        mean_std(
                            r,
                            "energy_efficiency_mean",
                            "energy_efficiency_std",
                            100.0,
                            2,
                        )
                    },
                },
                Quantity {
                    heading: "success rate (%; clear by the ground-truth check)",
                    paper: 5,
                    measured: |r| percent(r, "success_rate"),
                },
                Quantity {
                    heading: "offline time (s, mean)",
                    paper: 6,
                    measured: |r| mean_std(r, "offline_time_s_mean", "", 1.0, 3),
                },
                Quantity {
                    heading: "online time (s, mean)",
                    paper: 7,
                    measured: |r| mean_std(r, "online_time_s_mean", "", 1.0, 4),
                },
            ],
        ),
        _ => ("", &[]),
    }
}

/// A table with the paper's values (grey) and the measured ones side by side in the same row,
/// one row per (key, method) of `measured`, for the experiments of [`PAPER`]; `None` for others.
fn side_by_side(experiment: &str, measured: &[serde_json::Value]) -> Option<String> {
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
                escape(&(q.measured)(r))
            );
        }
        let _ = write!(h, "<td>{}</td></tr>", r["n"]);
    }
    h.push_str("</table>");
    Some(h)
}

/// The HTML of one experiment's section: the side-by-side table, the figures (each a link to
/// itself at full size), and, folded, every measured field, the run's text and the file list.
fn section_html(
    name: &str,
    secs: f64,
    summary: &ExperimentSummary,
    opts: &ExperimentOptions,
) -> String {
    let mut body = format!("<p class=\"meta\">ran in {secs:.2} s</p>");
    let json_path = opts.out_dir.join(format!("{name}.json"));
    let rows = std::fs::read_to_string(&json_path)
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .and_then(|v| v.as_array().cloned());
    if let Some(rows) = &rows {
        if let Some(t) = side_by_side(name, rows) {
            body.push_str(&t);
        }
    }
    for f in &summary.files {
        if f.extension().is_some_and(|e| e == "svg") {
            let file = escape(
                &f.file_name()
                    .map(|n| n.to_string_lossy())
                    .unwrap_or_default(),
            );
            let _ = write!(
                body,
                "<figure><a href=\"{file}\" title=\"open at full size\"><img src=\"{file}\" alt=\"{file}\"></a>\
                 <figcaption>{file} (click to enlarge)</figcaption></figure>"
            );
        }
    }
    if let Some(rows) = &rows {
        let _ = write!(
            body,
            "<details><summary>every measured field ({name}.json)</summary>{}</details>",
            json_table(rows)
        );
    }
    let _ = write!(
        body,
        "<details><summary>the run's text summary</summary><pre>{}</pre></details>",
        escape(&summary.text)
    );
    let links: Vec<String> = summary
        .files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().to_string()))
        .map(|n| format!("<a href=\"{0}\">{0}</a>", escape(&n)))
        .collect();
    let _ = write!(body, "<p class=\"files\">files: {}</p>", links.join(" · "));
    body
}

/// The page around the sections' HTML.
fn page(body: &str, opts: &ExperimentOptions) -> String {
    format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>tcpromp report</title><style>\
         body{{font-family:sans-serif;max-width:1340px;margin:1.5em auto;padding:0 1em;color:#222;box-sizing:border-box}}\
         table{{border-collapse:collapse;margin:.5em 0;max-width:100%}}td,th{{border:1px solid #bbb;padding:3px 6px;text-align:right}}\
         th{{background:#eee;font-weight:600;text-align:center}}td:first-child,td:nth-child(2){{text-align:left}}\
         td.paper,th.paper{{color:#777;background:#fafafa}}p.cite{{margin-bottom:.2em;color:#555}}\
         table.raw{{font-size:12px}}table.raw th{{overflow-wrap:anywhere}}\
         figure{{margin:.8em 0}}figure img{{max-width:100%;height:auto;border:1px solid #ddd}}\
         figcaption{{color:#777;font-size:13px}}pre{{background:#f6f6f6;padding:.5em;white-space:pre-wrap;overflow-wrap:anywhere;font-size:12px}}\
         details{{margin:.4em 0}}summary{{cursor:pointer;color:#246}}\
         .error{{color:#b00;font-weight:bold}}.meta{{color:#777}}.files{{overflow-wrap:anywhere;font-size:13px}}</style></head><body>\
         <h1>tcpromp — the paper's experiments, reproduced</h1>\
         <p>Seed {seed}{quick}. Each table shows the paper's published numbers (grey) and ours as measured by this run in the same row; \
         times are this machine's wall-clock times.</p>\
         {body}</body></html>",
        seed = opts.seed,
        quick = if opts.quick {
            ", quick version (fewer configurations: the numbers are a smoke run, not the paper's sample sizes)"
        } else {
            ""
        },
    )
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
                body.push_str(&section_html(name, secs, &summary, opts));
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
    let html = page(&body, opts);
    let path = opts.out_dir.join("report.html");
    tcpromp::io::write_atomic(&path, html.as_bytes())?;
    files.push(path);
    match first_error {
        Some(e) => Err(e),
        None => Ok(ExperimentSummary { files, text }),
    }
}

/// Elements of the report that have no end tag.
const VOID_ELEMENTS: &[&str] = &["meta", "img", "br", "wbr", "hr", "link", "input"];

/// Checks a report page: it starts with the doctype, every non-void element is closed in order,
/// and every `src` / `href` names a file that exists in `dir` (the report's folder). Returns the
/// referenced files.
///
/// # Errors
/// A message naming the first unclosed or mismatched tag, or the first missing file.
pub fn check_page(html: &str, dir: &std::path::Path) -> std::result::Result<Vec<String>, String> {
    if !html.starts_with("<!DOCTYPE html>") {
        return Err("the page does not start with <!DOCTYPE html>".into());
    }
    let mut open: Vec<String> = Vec::new();
    let mut referenced = Vec::new();
    let mut rest = &html["<!DOCTYPE html>".len()..];
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest
            .find('>')
            .ok_or_else(|| format!("unterminated tag at …{}", &rest[..rest.len().min(40)]))?;
        let tag = &rest[..end];
        rest = &rest[end + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            match open.pop() {
                Some(o) if o == name => {}
                other => return Err(format!("</{name}> closes {other:?}")),
            }
            continue;
        }
        let name: String = tag
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric())
            .collect::<String>()
            .to_ascii_lowercase();
        if name.is_empty() {
            return Err(format!("malformed tag <{tag}>"));
        }
        for attribute in ["src=\"", "href=\""] {
            if let Some(a) = tag.find(attribute) {
                let value = &tag[a + attribute.len()..];
                let value = &value[..value.find('"').ok_or("unterminated attribute")?];
                let file = value.replace("&amp;", "&").replace("&quot;", "\"");
                if !dir.join(&file).is_file() {
                    return Err(format!(
                        "<{name}> refers to {file}, which is not in {}",
                        dir.display()
                    ));
                }
                referenced.push(file);
            }
        }
        if name == "style" {
            let close = rest.find("</style>").ok_or("<style> is not closed")?;
            rest = &rest[close + "</style>".len()..];
            continue;
        }
        if !VOID_ELEMENTS.contains(&name.as_str()) {
            open.push(name);
        }
    }
    match open.last() {
        Some(o) => Err(format!("<{o}> is not closed")),
        None => Ok(referenced),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_values_sit_in_the_measured_row() {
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
        let h = side_by_side("table5", &rows).unwrap();
        let trs: Vec<&str> = h.split("<tr>").skip(3).collect();
        assert_eq!(trs.len(), 2);
        assert!(trs[0].contains("0.15 ± 0.05") && trs[0].contains("1.500 ± 0.250"));
        assert!(trs[0].contains("304.2 ± 42.4 s") && trs[0].contains("50.00"));
        assert!(trs[1].contains("0.76 ± 0.13") && trs[1].contains("— (no success)"));
        assert!(trs[1].contains("STOMP") && trs[1].contains("varying"));
        let rows = vec![serde_json::json!({"bucket": "0.4-0.6", "method": "dmp",
            "similarity_mean": 0.5, "similarity_std": 0.125, "n": 12})];
        let h = side_by_side("table2", &rows).unwrap();
        let tr = h.split("<tr>").nth(3).unwrap();
        assert!(
            tr.contains("DMPs") && tr.contains("0.7654 ± 0.1318") && tr.contains("0.5000 ± 0.1250")
        );
        let rows = vec![
            serde_json::json!({"scenario": "segment_2", "method": "cpromp",
            "optimized_parameters": 665.0, "optimized_parameters_std": 0.0,
            "optimization_time_s_mean": 1.0, "optimization_time_s_std": 0.5,
            "success_rate": 0.75, "range_kept_mean": 0.5, "range_kept_std": 0.25, "n": 3}),
        ];
        let h = side_by_side("table4", &rows).unwrap();
        let tr = h.split("<tr>").nth(3).unwrap();
        assert!(tr.contains("segment II") && tr.contains("ref. [22]") && tr.contains("1365.38"));
        assert!(tr.contains("75.00") && tr.contains("50.00 ± 25.00"));
    }

    fn summary(dir: &std::path::Path, files: &[&str]) -> ExperimentSummary {
        ExperimentSummary {
            files: files.iter().map(|f| dir.join(f)).collect(),
            text: "a <summary> & more".into(),
        }
    }

    #[test]
    fn the_page_is_well_formed_and_refers_only_to_files_that_exist() {
        let dir = tempfile::tempdir().unwrap();
        let opts = ExperimentOptions {
            out_dir: dir.path().to_path_buf(),
            quick: true,
            seed: 1,
            configurations: None,
            cpromp_configurations: None,
        };
        let rows = r#"[{"bucket": "0.0-0.2", "method": "ours", "similarity_mean": 0.99,
            "similarity_std": 0.01, "n": 4}]"#;
        std::fs::write(dir.path().join("table2.json"), rows).unwrap();
        std::fs::write(dir.path().join("fig6a.svg"), "<svg/>").unwrap();
        let mut body = section_html(
            "table2",
            1.0,
            &summary(dir.path(), &["table2.json", "fig6a.svg"]),
            &opts,
        );
        body.push_str("<p class=\"error\">FAILED: x &lt; y</p>");
        let html = page(&body, &opts);
        let referenced = check_page(&html, dir.path()).unwrap();
        assert!(
            referenced.contains(&"fig6a.svg".to_string()),
            "{referenced:?}"
        );
        assert!(html.contains("0.9845 ± 0.0184") && html.contains("0.9900 ± 0.0100"));
        // The checker finds what it is for.
        let missing = page(
            &section_html("table2", 1.0, &summary(dir.path(), &["gone.svg"]), &opts),
            &opts,
        );
        assert!(
            check_page(&missing, dir.path())
                .unwrap_err()
                .contains("gone.svg")
        );
        let unclosed = html.replace("</table>", "");
        assert!(check_page(&unclosed, dir.path()).is_err());
    }

    /// With `TCPROMP_REPORT_DIR` set to the folder of a real `experiment paper` run, checks its
    /// report.html the same way (the suite itself does not run the experiments for this).
    #[test]
    fn a_real_report_is_well_formed_when_one_is_given() {
        let Some(dir) = std::env::var_os("TCPROMP_REPORT_DIR") else {
            return;
        };
        let dir = std::path::PathBuf::from(dir);
        let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
        let referenced = check_page(&html, &dir).unwrap();
        assert!(
            referenced.iter().any(|f| f.ends_with(".svg")),
            "{referenced:?}"
        );
    }
}
