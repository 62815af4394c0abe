//! `ProMP`: learning from joint trajectories, marginals, sampling, conditioning and the JSON
//! file of `tcpromp encode` (paper §2.1.2). Names follow movement_primitives' `ProMP`.

use crate::convert::{lib, matrix, run, to_array1, to_array2, to_array3, vector};
use nalgebra::DMatrix;
use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rand::SeedableRng;
use std::path::PathBuf;
use tcpromp::promp::{Basis, DEFAULT_OVERLAP, FitOptions, ProMp};
use tcpromp::trajectory::JointTrajectory;

/// The most values (n × steps × joints) one `sample_trajectories` call returns: 800 MB of float64,
/// so that a mistyped `n` is an error, not an allocation failure (which would abort).
const MAX_SAMPLE_VALUES: usize = 100_000_000;

/// Per-step means and standard deviations, each (n_steps, D).
type MeanStd<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// A probabilistic movement primitive over joint trajectories: weights w ~ N(μ_w, Σ_w) of K
/// normalised Gaussian basis functions per joint, at phases z_t = t / (T − 1).
#[pyclass(frozen, module = "tcpromp", name = "ProMP")]
pub struct PyProMp {
    pub(crate) inner: ProMp,
}

impl PyProMp {
    fn steps(&self, n_steps: Option<usize>) -> PyResult<usize> {
        let n = n_steps.unwrap_or(self.inner.n_steps());
        if n < 2 {
            return Err(PyValueError::new_err(format!(
                "n_steps {n}: a trajectory needs at least 2 steps"
            )));
        }
        lib(tcpromp::trajectory::ensure_n_steps_bounded("n_steps", n))?;
        Ok(n)
    }
}

#[pymethods]
impl PyProMp {
    /// Learns a ProMP from joint trajectories (`tcpromp encode`): a list of arrays (steps,
    /// joints) or one array (n, steps, joints). With `n_steps`, each is first resampled linearly
    /// to n_steps (its rows taken as uniform in time, as encode does for a CSV); without, all
    /// must have the same number of steps. Ridge regression per trajectory, then the mean and
    /// the maximum-likelihood covariance plus `cov_regularization`·I.
    #[staticmethod]
    #[pyo3(signature = (trajectories, n_basis = 35, *, n_steps = None,
        ridge = tcpromp::promp::model::DEFAULT_RIDGE,
        cov_regularization = tcpromp::promp::model::DEFAULT_COV_REGULARIZATION,
        dof_names = None))]
    fn from_trajectories(
        py: Python<'_>,
        trajectories: &Bound<'_, PyAny>,
        n_basis: usize,
        n_steps: Option<usize>,
        ridge: f64,
        cov_regularization: f64,
        dof_names: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let mut data: Vec<DMatrix<f64>> = Vec::new();
        let items = trajectories.try_iter().map_err(|_| {
            PyValueError::new_err("trajectories: expected a list of (steps, joints) arrays")
        })?;
        for (i, t) in items.enumerate() {
            data.push(matrix(&t?, &format!("trajectories[{i}]"))?);
        }
        let n_dofs = data.first().map_or(0, |m| m.ncols());
        let names = dof_names.unwrap_or_else(|| (1..=n_dofs).map(|k| format!("q{k}")).collect());
        let inner = run(py, move || {
            if let Some(n) = n_steps {
                for (i, m) in data.iter_mut().enumerate() {
                    let r = m.nrows();
                    let times = (0..r).map(|k| k as f64 / (r.max(2) - 1) as f64).collect();
                    let tr = JointTrajectory::new(times, m.clone()).map_err(|e| {
                        tcpromp::Error::invalid(format!("trajectories[{i}]"), e.to_string())
                    })?;
                    *m = tr.resample(n)?;
                }
            }
            let options = FitOptions {
                basis: Basis::new(n_basis, DEFAULT_OVERLAP)?,
                ridge,
                cov_regularization,
                ..FitOptions::default()
            };
            ProMp::fit(&data, names, &options)
        })?;
        Ok(PyProMp { inner })
    }

    /// A ProMP from its JSON text (the format of `tcpromp encode` and `to_json`).
    #[staticmethod]
    #[pyo3(signature = (text, source_name = "<string>"))]
    fn from_json(py: Python<'_>, text: &str, source_name: &str) -> PyResult<Self> {
        let inner = run(py, || ProMp::from_json(text, source_name))?;
        Ok(PyProMp { inner })
    }

    /// Loads a ProMP file.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = run(py, || ProMp::load(&path))?;
        Ok(PyProMp { inner })
    }

    /// The ProMP as JSON text.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Writes the ProMP file (atomically).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        run(py, || self.inner.save(&path))
    }

    /// Number of joints D.
    #[getter]
    fn n_dofs(&self) -> usize {
        self.inner.n_dofs()
    }

    /// Number of joints D (movement_primitives' name).
    #[getter]
    fn n_dims(&self) -> usize {
        self.inner.n_dofs()
    }

    /// Basis functions per joint K.
    #[getter]
    fn n_weights_per_dim(&self) -> usize {
        self.inner.n_basis()
    }

    /// Basis functions per joint K (same as `n_weights_per_dim`).
    #[getter]
    fn n_basis(&self) -> usize {
        self.inner.n_basis()
    }

    /// Steps T of the trajectories it was learned from.
    #[getter]
    fn n_steps(&self) -> usize {
        self.inner.n_steps()
    }

    /// Number of trajectories it was learned from.
    #[getter]
    fn n_demos(&self) -> usize {
        self.inner.n_demos()
    }

    /// Joint names.
    #[getter]
    fn dof_names(&self) -> Vec<String> {
        self.inner.dof_names().to_vec()
    }

    /// Weight mean μ_w, shape (D·K,), dof-major.
    #[getter]
    fn w_mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, self.inner.w_mean().as_slice())
    }

    /// Weight covariance Σ_w, shape (D·K, D·K).
    #[getter]
    fn w_cov<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array2(py, self.inner.w_cov())
    }

    /// Observation noise variance per joint, shape (D,).
    #[getter]
    fn noise_var<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_array1(py, self.inner.noise_var())
    }

    /// The mean trajectory Ψᵀμ_w, shape (n_steps, D) (default: the ProMP's T).
    #[pyo3(signature = (n_steps = None))]
    fn mean_trajectory<'py>(
        &self,
        py: Python<'py>,
        n_steps: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.steps(n_steps)?;
        Ok(to_array2(
            py,
            &self.inner.trajectory(self.inner.w_mean(), n),
        ))
    }

    /// Per-step marginals: (mean, std), each of shape (n_steps, D); std includes the
    /// observation noise.
    #[pyo3(signature = (n_steps = None))]
    fn marginals<'py>(&self, py: Python<'py>, n_steps: Option<usize>) -> PyResult<MeanStd<'py>> {
        let n = self.steps(n_steps)?;
        let m = run(py, || Ok(self.inner.marginals_at(n)))?;
        let d = self.inner.n_dofs();
        Ok((
            crate::convert::rows_to_array2(py, &m.mu, d),
            crate::convert::rows_to_array2(py, &m.sigma, d),
        ))
    }

    /// Per-step variances σ², shape (n_steps, D) (movement_primitives' `var_trajectory`; ours
    /// includes the observation noise).
    #[pyo3(signature = (n_steps = None))]
    fn var_trajectory<'py>(
        &self,
        py: Python<'py>,
        n_steps: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.steps(n_steps)?;
        let m = run(py, || Ok(self.inner.marginals_at(n)))?;
        let var: Vec<Vec<f64>> = m
            .sigma
            .iter()
            .map(|row| row.iter().map(|s| s * s).collect())
            .collect();
        Ok(crate::convert::rows_to_array2(
            py,
            &var,
            self.inner.n_dofs(),
        ))
    }

    /// `n` trajectories from weights sampled with a seeded ChaCha8 generator (`tcpromp sample
    /// --seed`), shape (n, n_steps, D).
    #[pyo3(signature = (n, seed = 0, n_steps = None))]
    fn sample_trajectories<'py>(
        &self,
        py: Python<'py>,
        n: usize,
        seed: u64,
        n_steps: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let t = self.steps(n_steps)?;
        let values = n.saturating_mul(t).saturating_mul(self.inner.n_dofs());
        if values > MAX_SAMPLE_VALUES {
            return Err(PyValueError::new_err(format!(
                "n {n}: {n} × {t} steps × {} joints = {values} values, above the {MAX_SAMPLE_VALUES} \
                 one call returns; sample in batches",
                self.inner.n_dofs()
            )));
        }
        let samples = run(py, || {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            Ok(self.inner.sample_trajectories(n, t, &mut rng))
        })?;
        Ok(to_array3(py, &samples, t, self.inner.n_dofs()))
    }

    /// The ProMP conditioned on joint values `q` at phase `z` ∈ [0, 1] with per-joint standard
    /// deviation `q_std` (0: an exact via-point).
    fn condition(
        &self,
        py: Python<'_>,
        z: f64,
        q: &Bound<'_, PyAny>,
        q_std: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let (q, s) = (vector(q, "q")?, vector(q_std, "q_std")?);
        if !(0.0..=1.0).contains(&z) {
            return Err(PyValueError::new_err(format!(
                "z {z}: the phase must be in [0, 1]"
            )));
        }
        let inner = run(py, || self.inner.condition(z, &q, &s))?;
        Ok(PyProMp { inner })
    }

    fn __repr__(&self) -> String {
        format!(
            "ProMP(n_dofs={}, n_weights_per_dim={}, n_steps={}, n_demos={})",
            self.inner.n_dofs(),
            self.inner.n_basis(),
            self.inner.n_steps(),
            self.inner.n_demos()
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyProMp>()
}
