//! Tests of the report's HTML.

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
    let opts = ExperimentOptions::quick(dir.path(), 1);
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
    // The adaptation section and Table 4's Algorithm-2 column (issue 11 item 6).
    assert!(
        html.contains("§4.1 — one obstacle"),
        "no adaptation section"
    );
    assert!(
        html.contains(" executions)</td>"),
        "no Algorithm-2 numbers in Table 4"
    );
}

/// The adaptation section shows the paper's values beside ours, the per-mode counts, every
/// excluded mode and every failure with its reason, and a scene without a plan as an error.
#[test]
fn the_adaptation_section_shows_numbers_exclusions_and_failures() {
    let run = |ok: u64, failures: serde_json::Value| {
        serde_json::json!({"success": ok, "n": 4, "total_s": 2.5, "online_s_median": 0.0002,
            "check_s_median": 0.0009, "threshold_accepts": 5, "threshold_false_accepts": 1,
            "modes_per_segment": [{"left": 2, "right": ok - 2}], "failures": failures})
    };
    let mode = |m: &str, excluded: Option<&str>| {
        serde_json::json!({"mode": m, "excluded": excluded, "feature_steps": 12, "threshold": 7,
            "sweep": 16, "sweep_executed": 9, "sweep_executed_clear": 8, "separable": false,
            "grid_false_accepts": 1})
    };
    let doc = serde_json::json!({"quick": false, "n_executions": 4, "grid_per_axis": 4,
        "scenes": {
            "single_obstacle": {"offline_s": 1.25, "plan_reused": false,
                "plan": [{"index": 0, "modes": [mode("above", None), mode("left", None)]}],
                "uniform": run(4, serde_json::json!([])),
                "efficient": run(3, serde_json::json!([{"seed": 9, "reason": "segment 0: budget spent"}]))},
            "three_obstacles": {"offline_s": 3.0, "plan_reused": true,
                "plan": [{"index": 0, "modes": [mode("above", None)]},
                    {"index": 1, "modes": [mode("right", None), mode("left", Some("left: no tool-safe trajectory"))]}],
                "uniform": run(4, serde_json::json!([])), "efficient": run(4, serde_json::json!([]))},
            "infinitely_high": {"offline_s": 2.0,
                "plan": [{"index": 0, "modes": [mode("above", Some("above: obstacle top 1.00 m is out of reach")), mode("right", None)]}],
                "uniform": run(4, serde_json::json!([])), "efficient": run(4, serde_json::json!([]))},
            "varying_between": {"success": 0, "n": 4, "no_plan": "segment 1: every mode is excluded"},
        },
        "varied": {"hazardous": {"success": 1, "n": 2, "failures": [{"configuration": 1, "no_plan": "segment 1: no plan"}]}}});
    let h = adapt::section(&doc);
    for needle in [
        "§4.1",
        "1.79664 s",
        "4 / 4 (100 %)",
        "3 / 4 (75 %)",
        "left 2, right 2",
        "1 × segment 0: budget spent",
        // §4.2: the paper's segment II values beside ours in the right row.
        "<td class=\"paper\">15</td><td>12</td>",
        "9 of 16",
        "8 of 9",
        "no: 1 swept failures accepted",
        "segment II: left: no tool-safe trajectory",
        "Plans of three_obstacles were made once",
        "above: obstacle top 1.00 m is out of reach",
        "0.87882 s",
        "varying_between: no plan — segment 1: every mode is excluded",
        "0 / 4 (no plan)",
        "configuration 1: segment 1: no plan",
    ] {
        assert!(h.contains(needle), "{needle} missing in {h}");
    }
    let dir = tempfile::tempdir().unwrap();
    let opts = ExperimentOptions::new(dir.path(), 1);
    check_page(&page(&h, &opts), dir.path()).unwrap();
}
