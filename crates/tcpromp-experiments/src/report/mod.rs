//! The report: every experiment of the paper run in one go, written as one HTML page with the
//! measured tables beside the paper's, and the figures inline.

use crate::{ExperimentOptions, ExperimentSummary, Result};
use std::fmt::Write as _;

mod adapt;
mod check;
mod paper;
mod tables;
#[cfg(test)]
mod tests;

pub use check::check_page;
use tables::{escape, json_table, side_by_side};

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
    if name == "table4" {
        body.push_str(&table4_alg2_note(&opts.out_dir.join("table4_alg2.json")));
    }
    if name == "adapt" {
        let doc = std::fs::read_to_string(&json_path)
            .ok()
            .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok());
        match doc {
            Some(doc) => body.push_str(&adapt::section(&doc)),
            None => {
                let _ = write!(
                    body,
                    "<p class=\"error\">{} is missing or unreadable</p>",
                    escape(&json_path.display().to_string())
                );
            }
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

/// What Table 4's Algorithm-2 column counts, from `table4_alg2.json`.
fn table4_alg2_note(path: &std::path::Path) -> String {
    let Some(doc) = std::fs::read_to_string(path)
        .ok()
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
    else {
        return format!(
            "<p class=\"error\">{} is missing or unreadable: the Algorithm-2 column has no source</p>",
            escape(&path.display().to_string())
        );
    };
    let mut h = format!(
        "<p class=\"cite\">Algorithm-2 column: {} executions per configuration through Algorithm 2 \
         (offline plan, then online executions with the modes sampled uniformly), each through the \
         ground-truth check. single: the Table 4 problem's own scene; segments I–III: the \
         three-obstacle scene varied in the same ranges (not the same draw as the segment problems), \
         segment k counted in the executions that reached it; a configuration without a plan \
         fails only the segment its reason names (the other segments count it as not reached), \
         every segment only when the reason names none. The sampled column is the share of \
         trajectories sampled from the optimised ProMP that pass the check (ours alone; the paper \
         reports one success rate).",
        doc["executions_per_configuration"]
    );
    for r in doc["rates"].as_array().into_iter().flatten() {
        let (nr, np) = (
            r["not_reached"].as_u64().unwrap_or(0),
            r["no_plan"].as_u64().unwrap_or(0),
        );
        if nr > 0 || np > 0 {
            let _ = write!(
                h,
                " {}: {nr} executions did not reach it (stopped at an earlier segment, or no plan because of another segment), {np} configuration(s) without a plan because of this segment (their executions count as failures here; reasons in table4_alg2.json).",
                escape(r["scenario"].as_str().unwrap_or(""))
            );
        }
    }
    h.push_str("</p>");
    h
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
         .error{{color:#b00;font-weight:bold}}ul.reasons{{font-size:13px;color:#444;margin-top:.2em}}.meta{{color:#777}}.files{{overflow-wrap:anywhere;font-size:13px}}</style></head><body>\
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

/// The report page of already finished experiments: per experiment its name, its run time (s)
/// and its summary (the files it wrote into `opts.out_dir`), in order. [`run`] writes this page
/// after running every experiment of [`REPORT_EXPERIMENTS`].
pub fn page_for(finished: &[(&str, f64, &ExperimentSummary)], opts: &ExperimentOptions) -> String {
    let mut body = String::new();
    for (name, secs, summary) in finished {
        let _ = write!(body, "<section><h2>{name}</h2>");
        body.push_str(&section_html(name, *secs, summary, opts));
        body.push_str("</section>");
    }
    page(&body, opts)
}

/// Experiments the report runs, in order.
pub const REPORT_EXPERIMENTS: &[&str] = &["table2", "table3", "table4", "table5", "adapt"];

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
