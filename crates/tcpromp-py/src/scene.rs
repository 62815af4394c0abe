//! `Scene` (TOML files, or the same content as a dict), the ground-truth trajectory check
//! (`check`, method.md §7) with its `CheckReport`, and `JointTrajectory`.

use crate::convert::{
    json_to_py, lib, matrix, py_to_toml, record_to_py, run, to_array1, to_array2, vector,
};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};
use tcpromp::check::{CheckScene, CheckSettings, WallPoints, check_trajectory};
use tcpromp::geometry::RobotGeometry;
use tcpromp::scene::Scene;
use tcpromp::trajectory::JointTrajectory;

/// A scene resolved into the robot base frame: robot, obstacles, walls, start and end poses.
#[pyclass(frozen, module = "tcpromp", name = "Scene")]
pub struct PyScene {
    pub(crate) inner: Scene,
    /// The file it was loaded from, or `<dict>`.
    pub(crate) source: String,
}

#[pymethods]
impl PyScene {
    /// Loads a scene file (TOML; see scenes/README.md for the format).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = run(py, || Scene::load(&path))?;
        Ok(PyScene {
            inner,
            source: path.display().to_string(),
        })
    }

    /// A scene from TOML text; a relative URDF path is resolved against `base_dir`.
    #[staticmethod]
    #[pyo3(signature = (text, base_dir = None, source_name = "<string>"))]
    fn from_toml(
        py: Python<'_>,
        text: &str,
        base_dir: Option<PathBuf>,
        source_name: &str,
    ) -> PyResult<Self> {
        let base = base_dir.unwrap_or_else(|| PathBuf::from("."));
        let inner = run(py, || Scene::from_toml_str(text, source_name, &base))?;
        Ok(PyScene {
            inner,
            source: source_name.to_string(),
        })
    }

    /// A scene from a dict with the TOML file's content (tables as dicts, arrays as lists; a
    /// None value is left out).
    #[staticmethod]
    #[pyo3(signature = (scene, base_dir = None))]
    fn from_dict(
        py: Python<'_>,
        scene: &Bound<'_, PyDict>,
        base_dir: Option<PathBuf>,
    ) -> PyResult<Self> {
        let value = py_to_toml(scene.as_any(), "")?;
        let text = toml::to_string(&value).map_err(|e| {
            PyValueError::new_err(format!("scene dict: cannot be written as TOML: {e}"))
        })?;
        let base = base_dir.unwrap_or_else(|| PathBuf::from("."));
        let inner = run(py, || {
            Scene::from_toml_str(&text, "<dict>", Path::new(&base))
        })?;
        Ok(PyScene {
            inner,
            source: "<dict>".into(),
        })
    }

    /// Scene name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// Where the scene came from (the file, `<dict>` or `<string>`).
    #[getter]
    fn source(&self) -> String {
        self.source.clone()
    }

    /// Start tool position (m, base frame), or None.
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner
            .start
            .map(|p| to_array1(py, p.position.as_slice()))
    }

    /// End tool position (m, base frame), or None.
    #[getter]
    fn end<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.end.map(|p| to_array1(py, p.position.as_slice()))
    }

    /// The scene's robot.
    fn robot(&self) -> PyResult<crate::robot::Robot> {
        Ok(crate::robot::Robot {
            chain: std::sync::Arc::new(lib(self.inner.chain())?),
        })
    }

    /// The scene resolved into the base frame as a dict (`tcpromp scene --json`'s content).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.inner.to_json())
    }

    fn __repr__(&self) -> String {
        format!(
            "Scene({:?}, obstacles={}, walls={}, source={:?})",
            self.inner.name,
            self.inner.obstacles.len(),
            self.inner.walls.len(),
            self.source
        )
    }
}

/// A joint trajectory: strictly increasing times (s) and joint positions (steps, joints).
#[pyclass(frozen, module = "tcpromp", name = "JointTrajectory")]
pub struct PyJointTrajectory {
    pub(crate) inner: JointTrajectory,
}

#[pymethods]
impl PyJointTrajectory {
    /// A validated trajectory; `times` default to 0, 1, …, steps − 1.
    #[new]
    #[pyo3(signature = (q, times = None))]
    fn new(q: &Bound<'_, PyAny>, times: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        Ok(PyJointTrajectory {
            inner: joint_trajectory(q, times)?,
        })
    }

    /// Reads a joint trajectory CSV (`t,q1,…,qD`).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = run(py, || JointTrajectory::load(&path, None))?;
        Ok(PyJointTrajectory { inner })
    }

    /// Times, shape (steps,), s.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, &self.inner.times)
    }

    /// Joint positions, shape (steps, joints).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array2(py, &self.inner.q)
    }

    /// The CSV text `t,q1,…,qD` (what `tcpromp adapt` writes as trajectory.csv).
    fn to_csv(&self) -> String {
        self.inner.to_csv()
    }

    fn __len__(&self) -> usize {
        self.inner.n_steps()
    }

    fn __repr__(&self) -> String {
        format!(
            "JointTrajectory(steps={}, joints={})",
            self.inner.n_steps(),
            self.inner.n_dofs()
        )
    }
}

/// A joint trajectory from a JointTrajectory or an array q with optional times.
pub(crate) fn joint_trajectory(
    q: &Bound<'_, PyAny>,
    times: Option<&Bound<'_, PyAny>>,
) -> PyResult<JointTrajectory> {
    if let Ok(t) = q.cast::<PyJointTrajectory>() {
        if times.is_some() {
            return Err(PyValueError::new_err(
                "times: a JointTrajectory has its own times; give an array q to set them",
            ));
        }
        return Ok(t.get().inner.clone());
    }
    let q = matrix(q, "q")?;
    let times = match times {
        Some(t) => vector(t, "times")?,
        None => (0..q.nrows()).map(|i| i as f64).collect(),
    };
    lib(JointTrajectory::new(times, q))
}

/// The report of the ground-truth check: `clear` is the verdict; `to_dict()` has everything
/// (`tcpromp check --json`).
#[pyclass(frozen, module = "tcpromp")]
pub struct CheckReport {
    inner: tcpromp::check::CheckReport,
}

#[pymethods]
impl CheckReport {
    /// True only when there is no violation.
    #[getter]
    fn clear(&self) -> bool {
        self.inner.clear
    }

    /// Every violation, human-readable.
    #[getter]
    fn violations(&self) -> Vec<String> {
        self.inner.violations.clone()
    }

    /// Configurations checked.
    #[getter]
    fn n_samples(&self) -> usize {
        self.inner.n_samples
    }

    /// Distance of the first tool position from the scene's start (m).
    #[getter]
    fn start_error_m(&self) -> f64 {
        self.inner.start_error_m
    }

    /// Distance of the last tool position from the scene's end (m).
    #[getter]
    fn end_error_m(&self) -> f64 {
        self.inner.end_error_m
    }

    /// Smallest link–obstacle clearance over the trajectory (m), None without obstacles.
    #[getter]
    fn min_clearance_m(&self) -> Option<f64> {
        self.inner
            .obstacle_clearances
            .iter()
            .map(|p| p.min_clearance_m)
            .min_by(f64::total_cmp)
    }

    /// The full report as a dict (the JSON of `tcpromp check --json`).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        record_to_py(py, &self.inner)
    }

    fn __bool__(&self) -> bool {
        self.inner.clear
    }

    fn __repr__(&self) -> String {
        format!(
            "CheckReport(clear={}, violations={}, n_samples={})",
            self.inner.clear,
            self.inner.violations.len(),
            self.inner.n_samples
        )
    }
}

/// The ground-truth check of a joint trajectory in a scene (`tcpromp check`): dense linear
/// interpolation (`sub_steps` per step), every link–obstacle clearance ≥ `margin`, joint
/// limits, walls (tool point, or every link with `walls_all_links`), self-collision, and the
/// first/last tool positions within `tolerance` of the scene's start/end. `q`: an array
/// (steps, joints) with `times` (default 0, 1, …), or a JointTrajectory.
#[pyfunction]
#[pyo3(signature = (scene, q, times = None, *, sub_steps = 10, margin = 0.0, tolerance = 1e-3,
    walls_all_links = false))]
#[allow(clippy::too_many_arguments)]
fn check(
    py: Python<'_>,
    scene: &PyScene,
    q: &Bound<'_, PyAny>,
    times: Option<&Bound<'_, PyAny>>,
    sub_steps: usize,
    margin: f64,
    tolerance: f64,
    walls_all_links: bool,
) -> PyResult<CheckReport> {
    let trajectory = joint_trajectory(q, times)?;
    let scene = &scene.inner;
    let settings = CheckSettings {
        sub_steps,
        clearance_margin_m: margin,
        endpoint_tolerance_m: tolerance,
        wall_points: if walls_all_links {
            WallPoints::AllCapsules
        } else {
            WallPoints::ToolPoint
        },
    };
    let inner = run(py, || {
        let chain = scene.chain()?;
        let geometry = RobotGeometry::xarm7(&chain)?;
        let check_scene = CheckScene::from_scene(scene, &chain, &geometry)?;
        check_trajectory(&check_scene, &trajectory, &settings)
    })?;
    Ok(CheckReport { inner })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScene>()?;
    m.add_class::<PyJointTrajectory>()?;
    m.add_class::<CheckReport>()?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    Ok(())
}
