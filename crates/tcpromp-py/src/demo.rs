//! Demonstrations and their generalisation (paper §2.1.1): `load_demo`, `generalize`, and the
//! `ToolTrajectory` they return (times, positions, orientations; `tcpromp generalize`'s CSV).

use crate::convert::{lib, matrix, rows_to_array2, run, to_array1, vector};
use nalgebra::Vector3;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;
use tcpromp::demo::{self, Trajectory};
use tcpromp::generalize::{Task, Template, Variant};

/// A tool trajectory: times (s), positions (m) and optionally orientations (w, x, y, z).
#[pyclass(frozen, module = "tcpromp")]
pub struct ToolTrajectory {
    pub(crate) inner: Trajectory,
}

#[pymethods]
impl ToolTrajectory {
    /// Sample times, shape (steps,), s.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.inner.times_s)
    }

    /// Positions, shape (steps, 3), m.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self
            .inner
            .positions
            .iter()
            .map(|p| p.as_slice().to_vec())
            .collect();
        rows_to_array2(py, &rows, 3)
    }

    /// Orientations as unit quaternions w, x, y, z, shape (steps, 4); None for a position-only
    /// trajectory.
    #[getter]
    fn orientations<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        self.inner.orientations.as_ref().map(|o| {
            let rows: Vec<Vec<f64>> = o.iter().map(|q| vec![q.w, q.i, q.j, q.k]).collect();
            rows_to_array2(py, &rows, 4)
        })
    }

    /// The trajectory as one array, columns t, x, y, z, qw, qx, qy, qz (t, x, y, z without
    /// orientations): the CSV's columns.
    fn to_array<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let t = &self.inner;
        let rows: Vec<Vec<f64>> = (0..t.len())
            .map(|i| {
                let p = t.positions[i];
                let mut r = vec![t.times_s[i], p.x, p.y, p.z];
                if let Some(o) = &t.orientations {
                    r.extend([o[i].w, o[i].i, o[i].j, o[i].k]);
                }
                r
            })
            .collect();
        let n = if t.orientations.is_some() { 8 } else { 4 };
        rows_to_array2(py, &rows, n)
    }

    /// The CSV text `t,x,y,z,qw,qx,qy,qz` (what `tcpromp generalize --out` writes).
    fn to_csv(&self) -> String {
        demo::to_csv(&self.inner)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "ToolTrajectory(steps={}, duration_s={:.3}, orientations={})",
            self.inner.len(),
            self.inner.duration_s(),
            self.inner.orientations.is_some()
        )
    }
}

/// A demonstration from a path (CSV `t,x,y,z,qw,qx,qy,qz`) or an array with those columns
/// (or t, x, y, z): an array goes through the CSV reader's checks, so both give the same errors.
pub(crate) fn demo_from(obj: &Bound<'_, PyAny>) -> PyResult<Trajectory> {
    if let Ok(t) = obj.cast::<ToolTrajectory>() {
        return Ok(t.get().inner.clone());
    }
    if let Ok(path) = obj.extract::<PathBuf>() {
        return lib(demo::load_csv(&path));
    }
    let m = matrix(obj, "demo")?;
    let header = match m.ncols() {
        8 => "t,x,y,z,qw,qx,qy,qz",
        4 => "t,x,y,z",
        n => {
            return Err(PyValueError::new_err(format!(
                "demo: expected columns t,x,y,z,qw,qx,qy,qz (8) or t,x,y,z (4), got {n}"
            )));
        }
    };
    let mut text = String::from(header);
    text.push('\n');
    for i in 0..m.nrows() {
        let row: Vec<String> = m.row(i).iter().map(|v| format!("{v:?}")).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    lib(demo::parse_csv(&text, "demo array"))
}

fn position(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    let v = vector(obj, what)?;
    if v.len() != 3 {
        return Err(PyValueError::new_err(format!(
            "{what}: expected x, y, z (3 numbers), got {}",
            v.len()
        )));
    }
    if let Some(i) = v
        .iter()
        .position(|x| !x.is_finite() || x.abs() > tcpromp::io::MAX_POSITION_M)
    {
        return Err(PyValueError::new_err(format!(
            "{what}: value {} ({}) is not finite or beyond ±{} m",
            i + 1,
            v[i],
            tcpromp::io::MAX_POSITION_M
        )));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

fn quaternion(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<nalgebra::UnitQuaternion<f64>> {
    let v = vector(obj, what)?;
    if v.len() != 4 || v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what}: expected 4 finite numbers w, x, y, z"
        )));
    }
    tcpromp::io::unit_quaternion([v[0], v[1], v[2], v[3]]).map_err(|norm| {
        PyValueError::new_err(format!(
            "{what}: quaternion w,x,y,z has norm {norm:.6}, more than {} from 1; give a unit \
             quaternion",
            tcpromp::io::UNIT_QUATERNION_TOLERANCE
        ))
    })
}

/// Loads a demonstration CSV (`t,x,y,z,qw,qx,qy,qz`; s, m), optionally smoothed and resampled
/// to `steps` (the preparation `generalize` applies).
#[pyfunction]
#[pyo3(signature = (path, steps = None))]
fn load_demo(py: Python<'_>, path: PathBuf, steps: Option<usize>) -> PyResult<ToolTrajectory> {
    let inner = run(py, || {
        let raw = demo::load_csv(&path)?;
        match steps {
            Some(n) => demo::prepare(&raw, n),
            None => Ok(raw),
        }
    })?;
    Ok(ToolTrajectory { inner })
}

/// One demonstration generalised to a new start, end and via-points (paper §2.1.1,
/// `tcpromp generalize`). `demo`: a CSV path, an array with columns t,x,y,z,qw,qx,qy,qz, or a
/// ToolTrajectory; it is smoothed and resampled to `steps`. `via`: (step, (x, y, z)) pairs,
/// step indexing the output steps. `variant`: "paper" (scalar k) or "exact" (passes through
/// every via-point).
#[pyfunction]
#[pyo3(signature = (demo, start, end, via = Vec::new(), variant = "paper", *, steps = 30,
    start_orientation = None, end_orientation = None))]
#[allow(clippy::too_many_arguments)]
fn generalize(
    py: Python<'_>,
    demo: &Bound<'_, PyAny>,
    start: &Bound<'_, PyAny>,
    end: &Bound<'_, PyAny>,
    via: Vec<(Bound<'_, PyAny>, Bound<'_, PyAny>)>,
    variant: &str,
    steps: usize,
    start_orientation: Option<&Bound<'_, PyAny>>,
    end_orientation: Option<&Bound<'_, PyAny>>,
) -> PyResult<ToolTrajectory> {
    let variant: Variant = lib(variant.parse())?;
    if !(3..=tcpromp::trajectory::MAX_N_STEPS).contains(&steps) {
        return Err(PyValueError::new_err(format!(
            "steps {steps}: give 3 to {} output steps",
            tcpromp::trajectory::MAX_N_STEPS
        )));
    }
    let mut task = Task::new(position(start, "start")?, position(end, "end")?);
    for (i, (step, xyz)) in via.iter().enumerate() {
        let what = format!("via #{}", i + 1);
        let step: usize = step.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "{what}: STEP must be a whole number in 1..={}",
                steps - 2
            ))
        })?;
        if step >= steps {
            return Err(PyValueError::new_err(format!(
                "{what}: STEP {step} must be a whole number in 1..={}",
                steps - 2
            )));
        }
        task = task.with_via(step, position(xyz, &what)?);
    }
    if let Some(q) = start_orientation {
        task.start_orientation = Some(quaternion(q, "start_orientation")?);
    }
    if let Some(q) = end_orientation {
        task.end_orientation = Some(quaternion(q, "end_orientation")?);
    }
    let raw = demo_from(demo)?;
    let inner = run(py, || {
        let prepared = demo::prepare(&raw, steps)?;
        Template::from_trajectory(&prepared)?.generate(&task, variant)
    })?;
    Ok(ToolTrajectory { inner })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<ToolTrajectory>()?;
    m.add_function(wrap_pyfunction!(load_demo, m)?)?;
    m.add_function(wrap_pyfunction!(generalize, m)?)?;
    Ok(())
}
