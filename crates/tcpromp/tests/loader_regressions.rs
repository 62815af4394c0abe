//! Inputs the loader fuzzing found (RELIABILITY.md), kept as regression tests: each must be a
//! clear error from the loader, never a panic later in the computation.

use tcpromp::Error;
use tcpromp::optimize::task_space::TaskSpaceProblem;

const PROBLEM: &str = include_str!("../../../problems/one_obstacle.json");

/// The shipped problem with one entry replaced.
fn problem_with(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(PROBLEM).unwrap();
    edit(&mut v);
    serde_json::to_string(&v).unwrap()
}

fn invalid_reason(text: &str) -> String {
    match TaskSpaceProblem::parse(text, "fuzz.json") {
        Err(Error::InvalidInput { what, reason }) => format!("{what}: {reason}"),
        other => panic!("expected InvalidInput, got {other:?}"),
    }
}

#[test]
fn the_shipped_problem_still_loads() {
    assert!(TaskSpaceProblem::parse(PROBLEM, "one_obstacle.json").is_ok());
}

/// Fuzzing (issue 14): one basis or covariance entry set to 1e308 passed validation and the
/// prior's marginal σ overflowed to ∞, which panicked in `prior_ranges` ("the prior was
/// validated positive definite").
#[test]
fn entries_whose_square_overflows_are_rejected_with_their_place() {
    let basis = problem_with(|v| v["basis"][0][0] = 1e308.into());
    let r = invalid_reason(&basis);
    assert!(
        r.contains("basis row 0 index 0") && r.contains("1e308"),
        "{r}"
    );
    let cov = problem_with(|v| v["w_cov"][0][0] = 1e308.into());
    assert!(invalid_reason(&cov).contains("w_cov row 0 index 0"));
    let mean = problem_with(|v| v["w_mean"][3] = (-1e300).into());
    assert!(invalid_reason(&mean).contains("w_mean index 3"));
    let centre = problem_with(|v| v["repellers"][0]["center"][1] = 1e200.into());
    assert!(invalid_reason(&centre).contains("repellers[0].center index 1"));
}

/// Entries each within range whose products overflow: Ψ_t Σ_w Ψ_tᵀ = 1e100² · 1e140 = ∞.
#[test]
fn a_prior_whose_marginals_overflow_is_rejected() {
    let text = problem_with(|v| {
        let basis = v["basis"].as_array_mut().unwrap();
        for row in basis {
            for x in row.as_array_mut().unwrap() {
                *x = (x.as_f64().unwrap() * 1e100).into();
            }
        }
        let cov = v["w_cov"].as_array_mut().unwrap();
        for (i, row) in cov.iter_mut().enumerate() {
            for (j, x) in row.as_array_mut().unwrap().iter_mut().enumerate() {
                *x = (x.as_f64().unwrap() * 1e140 + if i == j { 1e140 } else { 0.0 }).into();
            }
        }
    });
    let r = invalid_reason(&text);
    assert!(r.contains("the prior's"), "{r}");
}
