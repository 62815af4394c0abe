//! Python bindings of tcpromp: a thin layer over the library, numpy `float64` arrays in and out
//! (rows are time: `(steps, joints)` or `(steps, 3)`), no logic of its own.
//!
//! | Python | library | CLI twin |
//! |---|---|---|
//! | `Robot`, `fk`, `ik` | `robot::{Chain, IkSolver}` | `tcpromp fk`, `tcpromp ik` |
//! | `load_demo`, `generalize` | `demo::{load_csv, prepare}`, `generalize::Template` | `tcpromp generalize` |
//! | `ProMP` | `promp::ProMp` | `tcpromp encode`, `tcpromp sample` |
//! | `Scene` | `scene::Scene` | every `--scene` |
//! | `check` | `check::check_trajectory` | `tcpromp check` |
//! | `optimize` | `optimize::robot::optimize_promp_with` | `tcpromp optimize --promp` |
//! | `adapt` | `adapt::{plan, Executor}`, `adapt::result::result_json` | `tcpromp adapt` |
//!
//! Errors: the library's bad-input errors become `ValueError` (file errors `OSError`) with the
//! library's message; a task without a solution raises `tcpromp.NoSolution`; a panic (a bug)
//! becomes `RuntimeError`, never an abort. Long computations release the GIL.

use pyo3::prelude::*;

mod adapt;
mod convert;
mod demo;
mod optimize;
mod promp;
mod robot;
mod scene;

pyo3::create_exception!(
    tcpromp,
    NoSolution,
    pyo3::exceptions::PyException,
    "The task has no solution: IK did not converge, no safe movement, a verification failed."
);

/// A deliberate panic inside the call wrapper, for the test that a panic becomes a
/// `RuntimeError` and never aborts the interpreter (not part of the API).
#[pyfunction]
fn _panic_for_tests(py: Python<'_>) -> PyResult<()> {
    convert::run(py, || -> tcpromp::Result<()> {
        panic!("deliberate panic (test of the boundary)")
    })
}

/// The native module `tcpromp._tcpromp` (re-exported by the `tcpromp` package).
#[pymodule]
fn _tcpromp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("NoSolution", m.py().get_type::<NoSolution>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    robot::register(m)?;
    demo::register(m)?;
    promp::register(m)?;
    scene::register(m)?;
    optimize::register(m)?;
    adapt::register(m)?;
    Ok(())
}
