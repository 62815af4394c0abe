//! `tcpromp experiment table4 --quick` end to end: the files exist, `table4.json` has the
//! documented row shape for both methods and all four scenarios, and every number is finite.

use tcpromp_experiments::{ExperimentOptions, run};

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
    let opts = ExperimentOptions {
        out_dir: dir.path().to_path_buf(),
        quick: true,
        seed: 1,
        configurations: None,
    };
    let summary = run("table4", &opts).unwrap_or_else(|e| panic!("{e}"));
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
}
