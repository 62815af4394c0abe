//! Tool, frame and point Jacobians against central finite differences of FK (proptest, a fixed
//! small number of cases), on the built-in xArm7 and on a URDF chain with a prismatic joint.

mod common;

use nalgebra::{Matrix6xX, Point3, Vector3};
use proptest::prelude::*;
use tcpromp::robot::{Chain, xarm7_gripper};

/// Tolerances named in one place.
mod tol {
    /// Central-difference step (rad or m).
    pub const H: f64 = 1e-6;
    /// Agreement of analytic and central-difference columns (O(h²) truncation + rounding/h).
    pub const FD: f64 = 1e-7;
}

const SLIDER: &str = include_str!("data/slider.urdf");

/// Central-difference 6 × n Jacobian of a frame: position rows, then the rotation vector of
/// R(q + h) R(q − h)ᵀ / 2h.
fn fd_frame_jacobian(chain: &Chain, q: &[f64], frame: usize) -> Matrix6xX<f64> {
    let mut j = Matrix6xX::zeros(q.len());
    for d in 0..q.len() {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[d] += tol::H;
        qm[d] -= tol::H;
        let tp = chain.fk(&qp).unwrap().frames[frame];
        let tm = chain.fk(&qm).unwrap().frames[frame];
        let v = (tp.translation.vector - tm.translation.vector) / (2.0 * tol::H);
        let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * tol::H);
        j.fixed_view_mut::<3, 1>(0, d).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, d).copy_from(&w);
    }
    j
}

fn check_all_frames(chain: &Chain, q: &[f64], local: Vector3<f64>) {
    let k = chain.fk(q).unwrap();
    let mut reused = Matrix6xX::zeros(chain.n_dofs());
    for frame in 0..chain.n_frames() {
        let fd = fd_frame_jacobian(chain, q, frame);
        let j = k.frame_jacobian(frame);
        k.frame_jacobian_into(frame, &mut reused);
        assert_eq!(j, reused);
        let diff = (&j - &fd).abs().max();
        assert!(diff < tol::FD, "frame {frame}: max diff {diff}\n{j}\n{fd}");
        // A point fixed on the frame: ∂p/∂q by differences of the moved point.
        let p = k.frames[frame] * Point3::from(local);
        let jp = k.point_jacobian(frame, &p.coords);
        for d in 0..q.len() {
            let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
            qp[d] += tol::H;
            qm[d] -= tol::H;
            let pp = chain.fk(&qp).unwrap().frames[frame] * Point3::from(local);
            let pm = chain.fk(&qm).unwrap().frames[frame] * Point3::from(local);
            let col = (pp - pm) / (2.0 * tol::H);
            let diff = (col - jp.column(d)).norm();
            assert!(diff < tol::FD, "frame {frame} dof {d}: {diff}");
        }
    }
    let tool = k.tool_jacobian();
    k.tool_jacobian_into(&mut reused);
    assert_eq!(tool, reused);
    assert_eq!(tool, k.frame_jacobian(chain.tool_frame()));
}

proptest! {
    #![proptest_config(common::proptest_config(24))]

    #[test]
    fn xarm7_jacobians_match_central_differences(
        q in proptest::collection::vec(-2.0f64..2.0, 7),
        local in proptest::array::uniform3(-0.1f64..0.1),
    ) {
        check_all_frames(&xarm7_gripper(), &q, Vector3::from(local));
    }

    #[test]
    fn prismatic_chain_jacobians_match_central_differences(
        q in proptest::array::uniform3(-0.9f64..0.9),
        local in proptest::array::uniform3(-0.1f64..0.1),
    ) {
        let chain = Chain::from_urdf_str(SLIDER, "slider", None).unwrap();
        check_all_frames(&chain, &q, Vector3::from(local));
    }
}
