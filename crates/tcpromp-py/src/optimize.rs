//! `optimize`: Algorithm 1 on a joint-space ProMP under a scene's chance constraints, then the
//! sampling verification (`tcpromp optimize --promp --scene`, method.md §6).

use crate::convert::run;
use crate::promp::PyProMp;
use crate::scene::PyScene;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use tcpromp::constraints::TaskConstraints;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::refit::RefitOptions;
use tcpromp::optimize::robot::{default_verify_options, optimize_promp_with};
use tcpromp::optimize::verify::{MIN_SAMPLES, VerifyOptions};

/// What `optimize` reports: `passed` is the sampling verdict (seeded Monte-Carlo over whole
/// trajectories, every constraint at every step); `estimated_all_feasible` is only Algorithm
/// 1's moment-matched estimate. `to_dict()` is `tcpromp optimize --report`'s JSON.
#[pyclass(frozen, module = "tcpromp")]
pub struct OptimizeReport {
    report: serde_json::Value,
    /// The sampling verification passed: every constraint at every step has a sampled
    /// probability ≥ α − 3 SE.
    #[pyo3(get)]
    passed: bool,
    /// Algorithm 1's own estimate (moment matching), not a check.
    #[pyo3(get, name = "estimated_all_feasible")]
    estimated: bool,
    /// Steps where a constraint had P < α at the start.
    #[pyo3(get)]
    feature_steps: Vec<usize>,
    /// Time of Optimisations 1 and 2 (s), the verification excluded.
    #[pyo3(get)]
    time_s: f64,
    /// Share of the initial 2σ ranges the optimised ProMP keeps.
    #[pyo3(get)]
    range_kept: f64,
    /// The verification's shortfalls in one line (empty when it passed).
    #[pyo3(get, name = "shortfalls")]
    shortfall: String,
}

#[pymethods]
impl OptimizeReport {
    /// The full report as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::json_to_py(py, &self.report)
    }

    fn __repr__(&self) -> String {
        format!(
            "OptimizeReport(passed={}, feature_steps={}, range_kept={:.3}, time_s={:.3})",
            self.passed,
            self.feature_steps.len(),
            self.range_kept,
            self.time_s
        )
    }
}

/// Algorithm 1 on `promp` under the chance constraints of `scene` (walls, obstacles as
/// repellers with clearance `margin`, start and end waypoints, joint ranges), then the refit and
/// the sampling verification with `samples` trajectories and `seed` (`tcpromp optimize --promp
/// --scene`). Returns (optimised ProMP, OptimizeReport); check `report.passed` before using it.
#[pyfunction]
#[pyo3(signature = (promp, scene, *, margin = 0.0, samples = None, seed = 1, sequential = false))]
fn optimize(
    py: Python<'_>,
    promp: &PyProMp,
    scene: &PyScene,
    margin: f64,
    samples: Option<usize>,
    seed: u64,
    sequential: bool,
) -> PyResult<(PyProMp, OptimizeReport)> {
    if !margin.is_finite() {
        return Err(PyValueError::new_err("margin must be finite"));
    }
    let n_samples = samples.unwrap_or(default_verify_options().n_samples);
    if n_samples < MIN_SAMPLES {
        return Err(PyValueError::new_err(format!(
            "samples {n_samples}: the verification needs at least {MIN_SAMPLES} per step"
        )));
    }
    let verify = VerifyOptions {
        n_samples,
        seed,
        ..VerifyOptions::default()
    };
    let (p, s) = (&promp.inner, &scene.inner);
    let result = run(py, || {
        let task = TaskConstraints::from_scene(s, p.n_steps(), margin)?;
        let opts = Algorithm1Options {
            sequential,
            ..Algorithm1Options::default()
        };
        optimize_promp_with(p, &task, &opts, &RefitOptions::default(), &verify)
    })?;
    let report = serde_json::to_value(result.report())
        .map_err(|e| PyValueError::new_err(format!("serialising the report: {e}")))?;
    let v = &result.verification;
    let out = OptimizeReport {
        report,
        passed: v.passed,
        estimated: result.marginals.estimated_all_feasible(),
        feature_steps: result.marginals.feature_steps.clone(),
        time_s: result.time_s,
        range_kept: result.range_kept,
        shortfall: if v.passed {
            String::new()
        } else {
            v.shortfall_summary(3)
        },
    };
    Ok((
        PyProMp {
            inner: result.promp,
        },
        out,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<OptimizeReport>()?;
    m.add_function(wrap_pyfunction!(optimize, m)?)?;
    Ok(())
}
