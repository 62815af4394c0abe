//! `tcpromp experiment table4 --quick` end to end: the files exist, `table4.json` has the
//! documented row shape for both methods and all four scenarios, every number is finite, and the
//! report of it and the quick `experiment adapt` shows the Algorithm-2 column and the adaptation
//! section.

use tcpromp_experiments::{ExperimentOptions, run_observed};

const FIELDS: [&str; 9] = [
    "scenario",
    "method",
    "optimized_parameters",
    "optimization_time_s_mean",
    "optimization_time_s_std",
    "success_rate",
    "range_kept_mean",
    "range_kept_std",
    "n",
];

fn all_numbers_finite(v: &serde_json::Value, path: &str) {
    match v {
        serde_json::Value::Number(n) => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            assert!(f.is_finite(), "{path} = {n} is not finite");
        }
        serde_json::Value::Null => panic!("{path} is null (a NaN or ∞ was written)"),
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                all_numbers_finite(x, &format!("{path}[{i}]"));
            }
        }
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                all_numbers_finite(x, &format!("{path}.{k}"));
            }
        }
        _ => {}
    }
}

#[test]
fn quick_table4_writes_the_documented_rows() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ExperimentOptions::quick(dir.path(), 1);
    // Progress through the library's observer: one report per problem, in order, 4 in all.
    let mut reports: Vec<(usize, usize, String)> = Vec::new();
    let mut observer = |p: &tcpromp::progress::Progress<'_>| {
        reports.push((p.done, p.total, p.stage.to_string()));
    };
    let summary = run_observed("table4", &opts, &mut observer).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        reports.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>(),
        vec![(1, 4), (2, 4), (3, 4), (4, 4)],
        "{reports:?}"
    );
    assert!(reports[0].2.contains("single c0"), "{reports:?}");
    assert!(summary.text.contains("paper"), "{}", summary.text);
    for f in [
        "table4.json",
        "table4.csv",
        "table4_problems.json",
        "table4_monte_carlo.json",
        "fig4b_segment_1.svg",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    let text = std::fs::read_to_string(dir.path().join("table4.json")).unwrap();
    let rows: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = rows.as_array().expect("an array of rows");
    assert_eq!(rows.len(), 8, "4 scenarios × 2 methods");
    for scenario in ["single", "segment_1", "segment_2", "segment_3"] {
        for method in ["ours", "cpromp"] {
            let row = rows
                .iter()
                .find(|r| r["scenario"] == scenario && r["method"] == method)
                .unwrap_or_else(|| panic!("no row {scenario}/{method}"));
            for f in FIELDS {
                assert!(row.get(f).is_some(), "{scenario}/{method}: no field {f}");
            }
            let rate = row["success_rate"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&rate), "{rate}");
            let kept = row["range_kept_mean"].as_f64().unwrap();
            assert!((0.0..=1.0 + 1e-9).contains(&kept), "{kept}");
            assert!(row["n"].as_u64().unwrap() >= 1);
            assert!(row["optimization_time_s_mean"].as_f64().unwrap() > 0.0);
        }
    }
    all_numbers_finite(&serde_json::Value::Array(rows.clone()), "table4");
    for f in ["table4_problems.json", "table4_monte_carlo.json"] {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join(f)).unwrap()).unwrap();
        all_numbers_finite(&v, f);
    }
    let svg = std::fs::read_to_string(dir.path().join("fig4b_segment_1.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("</svg>"));
    assert_algorithm_2_column_and_adaptation_report(dir.path(), &opts, &summary);
}

/// Issue 11 item 6: the quick Table 4 has the Algorithm-2 column (numbers for ours, none for
/// ref. [22]), and the report built from it and the quick `experiment adapt` (which reuses the
/// nominal scenes' plans made for the column) shows the column and the adaptation section with
/// numbers, not placeholders.
fn assert_algorithm_2_column_and_adaptation_report(
    dir: &std::path::Path,
    opts: &ExperimentOptions,
    summary: &tcpromp_experiments::ExperimentSummary,
) {
    use tcpromp_experiments::report::{check_page, page_for};
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table4.json")).unwrap()).unwrap();
    for r in &rows {
        let rate = r["alg2_success_rate"].as_f64();
        if r["method"] == "ours" {
            let rate = rate.unwrap_or_else(|| panic!("no Algorithm-2 rate: {r}"));
            assert!((0.0..=1.0).contains(&rate), "{r}");
            let n = r["alg2_executions"].as_u64().unwrap();
            assert!((1..=10).contains(&n), "{r}");
        } else {
            assert!(rate.is_none(), "ref. [22] has no Algorithm-2 run: {r}");
        }
    }
    let alg2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("table4_alg2.json")).unwrap())
            .unwrap();
    assert_eq!(alg2["executions_per_configuration"], 10);
    let adapt = tcpromp_experiments::run("adapt", opts).unwrap_or_else(|e| panic!("{e}"));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("adapt.json")).unwrap()).unwrap();
    let single = &doc["scenes"]["single_obstacle"];
    // The nominal single-obstacle plan was made for Table 4's column and reused.
    assert_eq!(single["plan_reused"], true, "{single}");
    for run in ["uniform", "efficient"] {
        let ok = single[run]["success"].as_u64().unwrap();
        let failures = single[run]["failures"].as_array().unwrap().len() as u64;
        assert_eq!(
            ok + failures,
            10,
            "every execution is a success or a failure with its reason"
        );
    }
    let html = page_for(&[("table4", 1.0, summary), ("adapt", 1.0, &adapt)], opts);
    check_page(&html, dir).unwrap_or_else(|e| panic!("{e}"));
    // The column: every ours row has "<rate> (<n> executions)", a number, not a dash.
    let cells: Vec<&str> = html
        .split("<td>")
        .filter(|c| c.contains(" executions)</td>"))
        .collect();
    assert_eq!(cells.len(), 4, "one Algorithm-2 cell per ours row");
    for c in cells {
        let number = c.split(' ').next().unwrap();
        assert!(number.parse::<f64>().is_ok(), "{c}");
    }
    for needle in [
        "§4.1 — one obstacle",
        "§4.2 — three high hazardous obstacles",
        "fig3c_single_obstacle.svg",
        "fig4d_three_obstacles.svg",
    ] {
        assert!(html.contains(needle), "{needle} missing from the report");
    }
    let successes = format!("{} / 10 (", single["uniform"]["success"]);
    assert!(html.contains(&successes), "{successes} missing");
}

/// Issue 10 item 8d: on a Table 4 problem (the single-obstacle scenario, configuration 0 at the
/// quick build size, seed 7), ours keeps more of the initial 2σ ranges than ref. [22] at its full
/// default budget (10 rounds × ≤ 500 L-BFGS iterations), and as many of 100 seeded sampled
/// trajectories pass the ground-truth check. One problem and one seed (ref. [22]'s full budget
/// costs tens of seconds); the full comparison is Table 4 itself.
#[test]
fn ours_keeps_more_range_than_ref22_at_its_full_budget_and_succeeds_as_often() {
    use tcpromp::optimize::Algorithm1Options;
    use tcpromp::optimize::promp::initial_marginals;
    use tcpromp::optimize::refit::RefitOptions;
    use tcpromp::optimize::robot::{optimize_promp, range_kept};
    use tcpromp_baselines::cpromp::CpOptions;
    use tcpromp_experiments::problems::{self, BuildOptions};
    use tcpromp_experiments::table4::{cpromp_robot, success};
    let build = BuildOptions {
        grid_per_axis: 3,
        segment_heights: 8,
        ..BuildOptions::default()
    };
    let problem = problems::build(problems::spec("single", 0, 7, &build).unwrap(), &build).unwrap();
    let ours = optimize_promp(
        &problem.promp,
        &problem.task,
        &Algorithm1Options::default(),
        &RefitOptions::default(),
    )
    .unwrap();
    let cp = cpromp_robot::run(&problem.promp, &problem.task, &CpOptions::default()).unwrap();
    let initial = initial_marginals(&problem.promp).unwrap();
    let cp_kept = range_kept(&initial, &initial_marginals(&cp.promp).unwrap()).unwrap();
    assert!(
        ours.range_kept > cp_kept,
        "range kept: ours {} vs ref. [22] {cp_kept}",
        ours.range_kept
    );
    let (n, seed) = (100, 1017);
    let ours_ok = success(&problem, &ours.promp, n, seed).unwrap();
    let cp_ok = success(&problem, &cp.promp, n, seed).unwrap();
    assert!(
        ours_ok >= cp_ok,
        "successes: ours {ours_ok}/{n}, ref. [22] {cp_ok}/{n}"
    );
    assert!(
        ours.verification.passed,
        "{:?}",
        ours.verification.shortfalls
    );
}
