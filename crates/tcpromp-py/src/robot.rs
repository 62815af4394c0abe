//! `Robot` (a serial chain: the built-in xArm7 or a URDF), forward and inverse kinematics; the
//! module-level `fk` / `ik` / `ik_path` are the bound methods of one built-in xArm7 with gripper
//! (as `tcpromp fk` / `tcpromp ik`). `ik` and `ik_path` read their keyword options through one
//! `IkCall` (`**kw`, typed and keyword-only as their `text_signature` shows).

use crate::NoSolution;
use crate::convert::{lib, matrix, run, vector};
use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use tcpromp::robot::{BUILTIN_ROBOTS, Chain, IkOptions, IkSolver, IkStatus, IkTarget, Kinematics};

/// A robot: a serial kinematic chain from the base link to the tool link.
#[pyclass(frozen, module = "tcpromp")]
pub struct Robot {
    pub(crate) chain: Arc<Chain>,
}

fn xarm7() -> &'static Arc<Chain> {
    static XARM7: OnceLock<Arc<Chain>> = OnceLock::new();
    XARM7.get_or_init(|| Arc::new(tcpromp::robot::xarm7_gripper()))
}

/// A pose as a 4 × 4 homogeneous matrix.
fn write_pose(pose: &Isometry3<f64>, out: &mut numpy::ndarray::ArrayViewMut2<'_, f64>) {
    let h = pose.to_homogeneous();
    for i in 0..4 {
        for j in 0..4 {
            out[[i, j]] = h[(i, j)];
        }
    }
}

fn pose_array<'py>(py: Python<'py>, pose: &Isometry3<f64>) -> Bound<'py, PyArray2<f64>> {
    let mut a = Array2::zeros((4, 4));
    write_pose(pose, &mut a.view_mut());
    a.into_pyarray(py)
}

/// The joint vector of `q` for the chain: the right count, finite, within the joint limits
/// (the checks of `tcpromp fk --q`).
fn joints(chain: &Chain, q: &[f64], what: &str) -> PyResult<()> {
    chain
        .check_limits(q)
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// An IK target from a 4 × 4 pose, 7 numbers (x, y, z, qw, qx, qy, qz) or 3 (a position).
fn target(pose: &Bound<'_, PyAny>, position_only: bool) -> PyResult<IkTarget> {
    let m = if let Ok(m) = matrix(pose, "pose") {
        if m.shape() != (4, 4) {
            return Err(PyValueError::new_err(format!(
                "pose: a matrix pose must be 4 × 4 (homogeneous), got {} × {}",
                m.nrows(),
                m.ncols()
            )));
        }
        Some(m)
    } else {
        None
    };
    let (p, wxyz) = match m {
        Some(m) => {
            let r = Matrix3::from_fn(|i, j| m[(i, j)]);
            let bottom = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)] - 1.0];
            let orth = (r.transpose() * r - Matrix3::identity()).abs().max();
            if !(orth < 1e-6 && r.determinant() > 0.0 && bottom.iter().all(|v| v.abs() < 1e-9)) {
                return Err(PyValueError::new_err(
                    "pose: the 4 × 4 matrix is not a rigid transform (rotation block not \
                     orthonormal with det +1, or last row not 0 0 0 1)",
                ));
            }
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
            (
                [m[(0, 3)], m[(1, 3)], m[(2, 3)]],
                Some([q.w, q.i, q.j, q.k]),
            )
        }
        None => {
            let v = vector(pose, "pose")?;
            match v.len() {
                7 => ([v[0], v[1], v[2]], Some([v[3], v[4], v[5], v[6]])),
                3 => ([v[0], v[1], v[2]], None),
                n => {
                    return Err(PyValueError::new_err(format!(
                        "pose: expected a 4 × 4 matrix, 7 numbers x,y,z,qw,qx,qy,qz or a \
                         position x,y,z, got {n} numbers"
                    )));
                }
            }
        }
    };
    if let Some(i) = p
        .iter()
        .position(|v| !v.is_finite() || v.abs() > tcpromp::io::MAX_POSITION_M)
    {
        return Err(PyValueError::new_err(format!(
            "pose: position value {} ({}) is not finite or beyond ±{} m",
            i + 1,
            p[i],
            tcpromp::io::MAX_POSITION_M
        )));
    }
    lib(match (wxyz, position_only) {
        (Some(w), false) => IkTarget::pose_wxyz(p, w),
        _ => IkTarget::position(p),
    })
}

#[pymethods]
impl Robot {
    /// A built-in robot by name: `xarm7` (with the xArm Gripper, tool link_tcp) or
    /// `xarm7-flange` (tool = flange).
    #[new]
    #[pyo3(signature = (name = "xarm7"))]
    fn new(name: &str) -> PyResult<Self> {
        match tcpromp::robot::builtin(name) {
            Some(c) => Ok(Robot { chain: Arc::new(c) }),
            None => Err(PyValueError::new_err(format!(
                "robot {name:?}: not a built-in robot ({}); load a URDF with Robot.from_urdf(path)",
                BUILTIN_ROBOTS.join(", ")
            ))),
        }
    }

    /// The built-in xArm7 with gripper (the robot of every scene).
    #[staticmethod]
    fn xarm7() -> Self {
        Robot {
            chain: xarm7().clone(),
        }
    }

    /// A robot from a URDF file; `tip` is the tool link (default: link_tcp when present, else
    /// the end of the longest chain from the root link).
    #[staticmethod]
    #[pyo3(signature = (path, tip = None))]
    fn from_urdf(py: Python<'_>, path: PathBuf, tip: Option<String>) -> PyResult<Self> {
        let chain = run(py, || Chain::from_urdf_file(&path, tip.as_deref()))?;
        Ok(Robot {
            chain: Arc::new(chain),
        })
    }

    /// Robot name.
    #[getter]
    fn name(&self) -> String {
        self.chain.name().to_string()
    }

    /// Number of movable joints.
    #[getter]
    fn n_dofs(&self) -> usize {
        self.chain.n_dofs()
    }

    /// Names of the movable joints, in the order of q.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.chain
            .dof_names()
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    /// Names of the chain's frames, base link first, tool link last.
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.chain.frame_names().to_vec()
    }

    /// Joint limits, shape (n_dofs, 2): lower, upper (rad; m for prismatic joints).
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let l = self.chain.limits();
        Array2::from_shape_fn((l.len(), 2), |(i, j)| if j == 0 { l[i].0 } else { l[i].1 })
            .into_pyarray(py)
    }

    /// Home configuration (the default initial guess of `ik`).
    #[getter]
    fn home<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        numpy::PyArray1::from_slice(py, self.chain.home())
    }

    /// Tool pose (4 × 4 homogeneous matrix in the base frame, m) of q; for q of shape
    /// (steps, n_dofs) an array (steps, 4, 4). q must be within the joint limits.
    fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let chain = &*self.chain;
        // Fast path: one configuration as a float64 array (the call overhead is measured).
        if let Ok(a) = q.extract::<numpy::PyReadonlyArray1<'_, f64>>() {
            let qv = a
                .as_slice()
                .map(<[f64]>::to_vec)
                .unwrap_or_else(|_| a.as_array().to_vec());
            joints(chain, &qv, "q")?;
            let mut k = Kinematics::new(chain);
            chain.fk_into(&qv, &mut k);
            return Ok(pose_array(py, k.tool()).into_any());
        }
        let as_np = py
            .import("numpy")?
            .call_method1("asarray", (q, "float64"))
            .map_err(|e| PyValueError::new_err(format!("q: not an array of numbers ({e})")))?;
        let ndim = as_np.getattr("ndim")?.extract::<usize>()?;
        if ndim == 1 {
            let qv = vector(&as_np, "q")?;
            joints(chain, &qv, "q")?;
            return Ok(pose_array(py, lib(chain.fk(&qv))?.tool()).into_any());
        }
        let m = matrix(&as_np, "q")?;
        let mut out = Array3::zeros((m.nrows(), 4, 4));
        let mut k = Kinematics::new(chain);
        for i in 0..m.nrows() {
            let row: Vec<f64> = m.row(i).iter().copied().collect();
            joints(chain, &row, &format!("q row {i}"))?;
            chain.fk_into(&row, &mut k);
            write_pose(
                k.tool(),
                &mut out.index_axis_mut(numpy::ndarray::Axis(0), i),
            );
        }
        Ok(out.into_pyarray(py).into_any())
    }

    /// Every frame's pose for one configuration: a dict link name → 4 × 4 matrix, base link
    /// first, the tool link last (what `tcpromp fk` prints).
    fn link_poses<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let qv = vector(q, "q")?;
        joints(&self.chain, &qv, "q")?;
        let k = lib(self.chain.fk(&qv))?;
        let d = PyDict::new(py);
        for (name, pose) in self.chain.frame_names().iter().zip(&k.frames) {
            d.set_item(name, pose_array(py, pose))?;
        }
        Ok(d)
    }

    /// Inverse kinematics within the joint limits (damped least squares, `tcpromp ik`): the
    /// joint vector that reaches `pose` (4 × 4 matrix, 7 numbers x,y,z,qw,qx,qy,qz, or x,y,z for
    /// a position). Starts from `initial` (default: home), then `restarts` seeded random starts.
    /// Raises NoSolution (with `.q` and `.report`) when it does not converge.
    #[pyo3(
        signature = (pose, initial = None, **kw),
        text_signature = "(self, pose, initial=None, *, position_only=False, restarts=20, seed=0)"
    )]
    fn ik<'p>(&self, pose: Any<'p>, initial: Option<Any<'p>>, kw: Option<Kw<'p>>) -> Out<'p> {
        let py = pose.py();
        let IkCall {
            chain,
            initial,
            options,
            position_only,
        } = IkCall::new(self, "ik", initial.as_ref(), kw)?;
        let target = target(&pose, position_only)?;
        let (tol_p, tol_r) = (options.position_tolerance_m, options.rotation_tolerance_rad);
        let report = run(py, || {
            IkSolver::new(&chain, options)?.solve(&target, &initial)
        })?;
        if report.converged() {
            return Ok(numpy::PyArray1::from_vec(py, report.q).into_any());
        }
        let names = chain.dof_names();
        let active: Vec<&str> = report.bounds_active.iter().map(|&d| names[d]).collect();
        let why = match report.status {
            IkStatus::BoundsActive => {
                format!("joints {} are held at their limits", active.join(", "))
            }
            _ => "the solver found no configuration closer to the target".to_string(),
        };
        let err = NoSolution::new_err(format!(
            "IK did not converge after {} restarts ({why}): position error {:.4} mm (tolerance \
             {:.4} mm), rotation error {:.4} mrad (tolerance {:.4} mrad); the pose may be out of \
             reach — try another initial or more restarts",
            report.restarts,
            report.position_error_m * 1e3,
            tol_p * 1e3,
            report.rotation_error_rad * 1e3,
            tol_r * 1e3
        ));
        let value = err.value(py);
        value.setattr("q", numpy::PyArray1::from_vec(py, report.q.clone()))?;
        value.setattr("report", crate::convert::record_to_py(py, &report)?)?;
        Err(err)
    }

    /// Trajectory IK (`tcpromp ik-path`): a JointTrajectory (the poses' times) reaching every
    /// pose of a tool trajectory (ToolTrajectory, CSV path or array t,x,y,z,qw,qx,qy,qz), each
    /// step warm-started from the previous one. Raises NoSolution naming the steps that did not
    /// converge.
    #[pyo3(
        signature = (poses, initial = None, **kw),
        text_signature = "(self, poses, initial=None, *, position_only=False, restarts=20, seed=0)"
    )]
    fn ik_path<'p>(&self, poses: Any<'p>, initial: Option<Any<'p>>, kw: Option<Kw<'p>>) -> Out<'p> {
        let py = poses.py();
        let call = IkCall::new(self, "ik_path", initial.as_ref(), kw)?;
        let (chain, initial, options) = (call.chain, call.initial, call.options);
        let position_only = call.position_only;
        let poses = crate::demo::demo_from(&poses)?;
        let (report, times) = run(py, || {
            let targets = IkTarget::along(&poses, position_only)?;
            Ok((
                chain.ik_trajectory(&targets, &initial, options)?,
                poses.times_s.clone(),
            ))
        })?;
        if let Some(why) = report.failure() {
            return Err(NoSolution::new_err(why));
        }
        let q = report.joint_matrix(chain.n_dofs());
        let inner = lib(tcpromp::trajectory::JointTrajectory::new(times, q))?;
        Ok(Bound::new(py, crate::scene::PyJointTrajectory { inner })?.into_any())
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot({:?}, n_dofs={}, tool={:?})",
            self.chain.name(),
            self.chain.n_dofs(),
            self.chain.frame_names()[self.chain.tool_frame()]
        )
    }
}

/// Registers `Robot` and the module-level `fk`, `ik` and `ik_path`: the bound methods of one
/// built-in xArm7 (with gripper), so they take the same arguments as `Robot`'s.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Robot>()?;
    let arm = Bound::new(m.py(), Robot::xarm7())?;
    for name in ["fk", "ik", "ik_path"] {
        m.add(name, arm.getattr(name)?)?;
    }
    Ok(())
}

/// `Bound<'py, PyAny>` (a short name, so that the IK methods' signatures fit one line).
type Any<'py> = Bound<'py, PyAny>;
/// The `**kw` of `ik` and `ik_path` (the keyword options).
type Kw<'py> = Bound<'py, PyDict>;
/// What the IK methods return.
type Out<'py> = PyResult<Bound<'py, PyAny>>;

/// What `ik` and `ik_path` share: the chain, the start (`initial`, checked against the chain, or
/// its home) and the keyword options `position_only` (default false), `restarts` (20) and `seed`
/// (0), which are keyword-only.
struct IkCall {
    chain: Arc<Chain>,
    initial: Vec<f64>,
    options: IkOptions,
    position_only: bool,
}

impl IkCall {
    /// Reads the start and the keywords of `method` (named in errors): an unknown keyword or one
    /// of the wrong type is a TypeError, as Python's own keywords are.
    fn new(
        robot: &Robot,
        method: &str,
        initial: Option<&Any<'_>>,
        kw: Option<Kw<'_>>,
    ) -> PyResult<Self> {
        let chain = robot.chain.clone();
        let initial = match initial {
            Some(i) if !i.is_none() => {
                let v = vector(i, "initial")?;
                joints(&chain, &v, "initial")?;
                v
            }
            _ => chain.home().to_vec(),
        };
        let mut options = IkOptions {
            restarts: 20,
            seed: 0,
            ..IkOptions::default()
        };
        let mut position_only = false;
        let wrong = |key: &str, what: &str| {
            PyTypeError::new_err(format!("{method}(): keyword '{key}' must be {what}"))
        };
        for (key, value) in kw.iter().flat_map(|d| d.iter()) {
            let key: String = key.extract()?;
            match key.as_str() {
                "position_only" => {
                    position_only = value.extract().map_err(|_| wrong(&key, "a bool"))?;
                }
                "restarts" => {
                    options.restarts = value
                        .extract()
                        .map_err(|_| wrong(&key, "a non-negative int"))?;
                }
                "seed" => {
                    options.seed = value
                        .extract()
                        .map_err(|_| wrong(&key, "a non-negative int"))?;
                }
                other => {
                    return Err(PyTypeError::new_err(format!(
                        "{method}() got an unexpected keyword argument '{other}' (it takes \
                         position_only, restarts, seed)"
                    )));
                }
            }
        }
        Ok(IkCall {
            chain,
            initial,
            options,
            position_only,
        })
    }
}
