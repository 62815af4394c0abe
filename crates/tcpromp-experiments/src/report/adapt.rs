//! The adaptation section of the report (`adapt.json`, paper §4.1, §4.2 and Figure 5): the
//! paper's numbers beside ours, and every failure and excluded mode with its reason.
//!
//! | table | paper | ours |
//! |---|---|---|
//! | §4.1 | 100 executions, 1.79664 s, 100 % | both mode choices: successes, total / offline / online time, per-mode counts |
//! | §4.2 | feature steps 10, 15, 3; thresholds 3, 12, 2; 71, 54, 58 of 100 executed, all clear; 315.07 s | per segment and usable mode: the same from the plan's grid sweep |
//! | Fig. 5 | 100 executions each, 100 %; 3.25874 s, 2.45945 s, 0.87882 s | successes, total time, modes used, excluded modes |

use super::escape;
use serde_json::Value;
use std::fmt::Write as _;

/// The paper's §4.2 per-segment values: (feature steps, threshold, executed of 100).
const PAPER_SEGMENTS: [(usize, usize, usize); 3] = [(10, 3, 71), (15, 12, 54), (3, 2, 58)];

/// The Figure 5 scenes: (scene, the paper's case, the paper's total time for 100 executions).
const FIGURE5: [(&str, &str, &str); 4] = [
    (
        "varying_between",
        "Fig. 5a: gripper between two obstacles",
        "3.25874 s",
    ),
    (
        "varying_above",
        "Fig. 5b: gripper above two obstacles",
        "2.45945 s",
    ),
    ("infinitely_high", "Fig. 5c: 1 m high bottle", "0.87882 s"),
    (
        "infinitely_high_pair",
        "Fig. 5c, our pair variant (not in the paper)",
        "—",
    ),
];

const ROMAN: [&str; 5] = ["I", "II", "III", "IV", "V"];

fn f(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn secs(v: &Value) -> String {
    f(v).map_or("—".into(), |s| {
        if s < 0.1 {
            format!("{:.2} ms", 1e3 * s)
        } else {
            format!("{s:.2} s")
        }
    })
}

fn successes(run: &Value) -> String {
    match (run["success"].as_u64(), run["n"].as_u64()) {
        (Some(s), Some(n)) => format!("{s} / {n} ({:.0} %)", 100.0 * s as f64 / n.max(1) as f64),
        _ => "—".into(),
    }
}

/// A scene's successes in `run`, or "0 / n (no plan)".
fn scene_successes(scene: &Value, run: &str) -> String {
    if scene["no_plan"].is_string() {
        return format!("0 / {} (no plan)", scene["n"]);
    }
    successes(&scene[run])
}

/// "I: left 5, right 3 · II: …" from a run's `modes_per_segment`.
fn modes_used(run: &Value) -> String {
    let Some(segs) = run["modes_per_segment"].as_array() else {
        return "—".into();
    };
    let one = segs.len() == 1;
    segs.iter()
        .enumerate()
        .map(|(k, m)| {
            let counts = m
                .as_object()
                .map(|o| {
                    o.iter()
                        .map(|(mode, c)| format!("{mode} {c}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_default();
            let counts = if counts.is_empty() {
                "none accepted".into()
            } else {
                counts
            };
            if one {
                counts
            } else {
                format!("{}: {counts}", ROMAN[k % 5])
            }
        })
        .collect::<Vec<_>>()
        .join(" · ")
}

/// The failures of a run, grouped by reason: "3 × reason".
fn failures(run: &Value) -> Vec<String> {
    let mut groups: Vec<(String, usize)> = Vec::new();
    for fl in run["failures"].as_array().into_iter().flatten() {
        let reason = fl["reason"]
            .as_str()
            .unwrap_or("(no reason recorded)")
            .to_string();
        match groups.iter_mut().find(|g| g.0 == reason) {
            Some(g) => g.1 += 1,
            None => groups.push((reason, 1)),
        }
    }
    groups
        .into_iter()
        .map(|(r, n)| format!("{n} × {r}"))
        .collect()
}

/// Excluded modes of a scene's plan: "segment I: above — reason".
fn exclusions(scene: &Value) -> Vec<String> {
    let mut out = Vec::new();
    let segs = scene["plan"].as_array();
    let one = segs.is_some_and(|s| s.len() == 1);
    for s in segs.into_iter().flatten() {
        let k = s["index"].as_u64().unwrap_or(0) as usize;
        for m in s["modes"].as_array().into_iter().flatten() {
            if let Some(r) = m["excluded"].as_str() {
                let seg = if one {
                    String::new()
                } else {
                    format!("segment {}: ", ROMAN[k % 5])
                };
                out.push(format!("{seg}{}", r));
            }
        }
    }
    out
}

fn list(title: &str, items: &[String], h: &mut String) {
    if items.is_empty() {
        return;
    }
    let _ = write!(
        h,
        "<p class=\"cite\">{}</p><ul class=\"reasons\">",
        escape(title)
    );
    for i in items {
        let _ = write!(h, "<li>{}</li>", escape(i));
    }
    h.push_str("</ul>");
}

/// Failures of both runs and the plan's exclusions of `scene`.
fn reasons(name: &str, scene: &Value, h: &mut String) {
    if let Some(r) = scene["no_plan"].as_str() {
        let _ = write!(
            h,
            "<p class=\"error\">{}: no plan — {}</p>",
            escape(name),
            escape(r)
        );
    }
    list(
        &format!("{name}: modes excluded by the offline stage, with their reasons"),
        &exclusions(scene),
        h,
    );
    for run in ["uniform", "efficient"] {
        list(
            &format!("{name}: failed executions ({run} mode choice), with their causes"),
            &failures(&scene[run]),
            h,
        );
    }
}

fn row(h: &mut String, cells: &[String], paper_cols: &[usize]) {
    h.push_str("<tr>");
    for (i, c) in cells.iter().enumerate() {
        let class = if paper_cols.contains(&i) {
            " class=\"paper\""
        } else {
            ""
        };
        let _ = write!(h, "<td{class}>{}</td>", escape(c));
    }
    h.push_str("</tr>");
}

fn section_41(doc: &Value, h: &mut String) {
    let s = &doc["scenes"]["single_obstacle"];
    if s.is_null() {
        return;
    }
    let (u, e) = (&s["uniform"], &s["efficient"]);
    h.push_str(
        "<h3>§4.1 — one obstacle (Figure 3)</h3><p class=\"cite\">Grey: the paper (100 executions, \
         modes sampled at random). Black: this run, one plan and the executions with seeds S, S+1, …; \
         \"uniform\" samples a non-excluded mode per attempt (the paper's reading), \"default\" is the \
         library's mode order (ModeChoice::Efficient). Every execution is checked by the ground-truth \
         check. Total time = offline + online + checks, on this machine's 2 shared cores.</p>\
         <table class=\"side\"><tr><th>quantity</th><th class=\"paper\">paper</th><th>ours, uniform</th><th>ours, default</th></tr>",
    );
    // Each quantity of the uniform run and of the default run.
    let both = |f: &dyn Fn(&Value) -> String| (f(u), f(e));
    let time = |key: &'static str| move |run: &Value| secs(&run[key]);
    let false_accepts = |run: &Value| {
        format!(
            "{} / {}",
            run["threshold_false_accepts"], run["threshold_accepts"]
        )
    };
    let offline = secs(&s["offline_s"]);
    let rows: [(&str, &str, (String, String)); 7] = [
        (
            "executions, successful",
            "100 / 100 (100 %)",
            both(&successes),
        ),
        (
            "total time",
            "1.79664 s (optimisation and adaptation in parallel)",
            both(&time("total_s")),
        ),
        ("offline (plan)", "—", (offline.clone(), offline)),
        (
            "online per execution, median (no checks)",
            "—",
            both(&time("online_s_median")),
        ),
        (
            "ground-truth checks per execution, median",
            "— (not done)",
            both(&time("check_s_median")),
        ),
        (
            "modes executed (Figure 3b)",
            "above, left, right (counts not given)",
            both(&modes_used),
        ),
        (
            "threshold false accepts / accepts (caught by the check)",
            "—",
            both(&false_accepts),
        ),
    ];
    for (q, p, (a, b)) in rows {
        row(h, &[q.into(), p.into(), a, b], &[1]);
    }
    h.push_str("</table>");
    reasons("single_obstacle", s, h);
}

fn section_42(doc: &Value, h: &mut String) {
    let s = &doc["scenes"]["three_obstacles"];
    if s.is_null() {
        return;
    }
    let _ = write!(
        h,
        "<h3>§4.2 — three high hazardous obstacles (Figure 4)</h3><p class=\"cite\">Grey: the paper \
         (the robot limited to moving right; 100 feature via-points per segment). Black: this run's plan \
         — per segment and usable mode, the feature steps, the threshold, and of the grid's via-points \
         ({} per axis) how many the threshold executes and how many of those pass the ground-truth \
         check. The paper's values sit in the <i>right</i> rows.</p>\
         <table class=\"side\"><tr><th>segment</th><th>mode</th><th class=\"paper\">feature steps</th><th>ours</th>\
         <th class=\"paper\">threshold</th><th>ours</th><th class=\"paper\">executed of the grid</th><th>ours</th>\
         <th class=\"paper\">of them clear</th><th>ours</th><th>threshold separates the sweep</th></tr>",
        doc["grid_per_axis"]
    );
    for seg in s["plan"].as_array().into_iter().flatten() {
        let k = seg["index"].as_u64().unwrap_or(0) as usize;
        for m in seg["modes"].as_array().into_iter().flatten() {
            if m["excluded"].is_string() {
                continue;
            }
            let mode = m["mode"].as_str().unwrap_or("");
            let paper = (mode == "right").then(|| PAPER_SEGMENTS.get(k)).flatten();
            let p = |v: Option<String>| v.unwrap_or_else(|| "—".into());
            let executed = m["sweep_executed"].as_u64().unwrap_or(0);
            row(
                h,
                &[
                    ROMAN[k % 5].into(),
                    mode.into(),
                    p(paper.map(|x| x.0.to_string())),
                    m["feature_steps"].to_string(),
                    p(paper.map(|x| x.1.to_string())),
                    m["threshold"].to_string(),
                    p(paper.map(|x| format!("{} of 100", x.2))),
                    format!("{executed} of {}", m["sweep"]),
                    p(paper.map(|x| format!("{} of {}", x.2, x.2))),
                    format!("{} of {executed}", m["sweep_executed_clear"]),
                    if m["separable"].as_bool() == Some(true) {
                        "yes".into()
                    } else {
                        format!("no: {} swept failures accepted", m["grid_false_accepts"])
                    },
                ],
                &[2, 4, 6, 8],
            );
        }
    }
    h.push_str("</table>");
    let (u, e) = (&s["uniform"], &s["efficient"]);
    let _ = write!(
        h,
        "<table class=\"side\"><tr><th>executions</th><th class=\"paper\">paper</th><th>ours, uniform</th><th>ours, default</th></tr>"
    );
    for (q, p, a, b) in [
        (
            "successful",
            "100 %".to_string(),
            successes(u),
            successes(e),
        ),
        (
            "total time",
            "315.07 s".into(),
            secs(&u["total_s"]),
            secs(&e["total_s"]),
        ),
        (
            "modes executed per segment",
            "right".into(),
            modes_used(u),
            modes_used(e),
        ),
        (
            "threshold false accepts / accepts (caught by the check)",
            "—".into(),
            format!(
                "{} / {}",
                u["threshold_false_accepts"], u["threshold_accepts"]
            ),
            format!(
                "{} / {}",
                e["threshold_false_accepts"], e["threshold_accepts"]
            ),
        ),
    ] {
        row(h, &[q.into(), p, a, b], &[1]);
    }
    h.push_str("</table>");
    reasons("three_obstacles", s, h);
}

fn section_5(doc: &Value, h: &mut String) {
    let present: Vec<_> = FIGURE5
        .iter()
        .filter(|(n, _, _)| !doc["scenes"][*n].is_null())
        .collect();
    if present.is_empty() {
        return;
    }
    h.push_str(
        "<h3>Figure 5 — relative positions and nearly infinitely high obstacles</h3>\
         <p class=\"cite\">Grey: the paper (100 executions each, all successful). Black: this run.</p>\
         <table class=\"side\"><tr><th>scene</th><th>case</th><th class=\"paper\">success</th><th>ours, uniform</th>\
         <th>ours, default</th><th class=\"paper\">total time</th><th>ours, uniform</th><th>modes executed (uniform)</th>\
         <th>modes excluded</th></tr>",
    );
    for (name, case, time) in &present {
        let s = &doc["scenes"][*name];
        let excluded = exclusions(s);
        row(
            h,
            &[
                (*name).into(),
                (*case).into(),
                if name.ends_with("pair") {
                    "—"
                } else {
                    "100 %"
                }
                .into(),
                scene_successes(s, "uniform"),
                scene_successes(s, "efficient"),
                (*time).into(),
                secs(&s["uniform"]["total_s"]),
                modes_used(&s["uniform"]),
                if excluded.is_empty() {
                    "none".into()
                } else {
                    format!("{} (reasons below)", excluded.len())
                },
            ],
            &[2, 5],
        );
    }
    h.push_str("</table>");
    for (name, _, _) in &present {
        reasons(name, &doc["scenes"][*name], h);
    }
}

fn section_varied(doc: &Value, h: &mut String) {
    let Some(v) = doc["varied"].as_object().filter(|v| !v.is_empty()) else {
        return;
    };
    h.push_str(
        "<h3>Varied configurations (one execution each, default mode choice)</h3>\
         <table class=\"side\"><tr><th>scenario</th><th>configurations successful</th></tr>",
    );
    for (name, r) in v {
        row(h, &[name.clone(), successes(r)], &[]);
    }
    h.push_str("</table>");
    for (name, r) in v {
        let items: Vec<String> = r["failures"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|fl| {
                let why = fl["no_plan"]
                    .as_str()
                    .map(str::to_string)
                    .unwrap_or_else(|| failures(fl).join("; "));
                format!("configuration {}: {why}", fl["configuration"])
            })
            .collect();
        list(
            &format!("{name}: failed configurations, with their causes"),
            &items,
            h,
        );
    }
}

/// The adaptation section's tables from `adapt.json` (`doc`).
pub(super) fn section(doc: &Value) -> String {
    let mut h = String::new();
    if doc["quick"].as_bool() == Some(true) {
        let _ = write!(
            h,
            "<p class=\"meta\">Quick run: {} executions per scene and mode choice, {} grid values per axis, scenes {} only.</p>",
            doc["n_executions"],
            doc["grid_per_axis"],
            doc["scenes"]
                .as_object()
                .map(|o| o.keys().cloned().collect::<Vec<_>>().join(", "))
                .unwrap_or_default()
        );
    }
    let reused: Vec<String> = doc["scenes"]
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(_, s)| s["plan_reused"].as_bool() == Some(true))
        .map(|(n, _)| n.clone())
        .collect();
    if !reused.is_empty() {
        let _ = write!(
            h,
            "<p class=\"meta\">Plans of {} were made once in this process (for Table 4's Algorithm-2 column) and reused here; their offline times are those of that one planning.</p>",
            escape(&reused.join(", "))
        );
    }
    section_41(doc, &mut h);
    section_42(doc, &mut h);
    section_5(doc, &mut h);
    section_varied(doc, &mut h);
    h
}
