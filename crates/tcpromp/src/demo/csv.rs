//! Demonstration files: `t,x,y,z,qw,qx,qy,qz` CSV (s, m) and the 4×4 camera → base transform.
//!
//! Validation follows issue 3: a header line, 8 columns, finite numbers, strictly increasing time,
//! at least [`MIN_SAMPLES`] samples, positions within ±[`crate::io::MAX_POSITION_M`], quaternion
//! norm within [`QUAT_NORM_TOL`] of 1 (then normalised). Every error names the file and the line.
//! Blank lines and lines starting with `#` are skipped.

use super::{MIN_SAMPLES, Trajectory};
use crate::{Error, Result};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use nalgebra::{Vector3, Vector4};
use std::path::Path;

/// The header of a demonstration file, in this column order.
pub const HEADER: [&str; 8] = ["t", "x", "y", "z", "qw", "qx", "qy", "qz"];

/// How far a quaternion's norm may be from 1 before a row is rejected: the one input rule,
/// [`crate::io::UNIT_QUATERNION_TOLERANCE`].
pub const QUAT_NORM_TOL: f64 = crate::io::UNIT_QUATERNION_TOLERANCE;

/// How far a camera → base matrix may be from a rigid transform (orthonormality, last row).
pub const RIGID_TOL: f64 = 1e-6;

/// Parses a demonstration CSV held in `text`; `source_name` (a file name) appears in errors.
///
/// # Errors
/// [`Error::Parse`] naming the line for a missing or wrong header, a wrong column count, a value
/// that is not a finite number, a time not after the previous one, a quaternion whose norm is not
/// within [`QUAT_NORM_TOL`] of 1, or fewer than [`MIN_SAMPLES`] samples (line 0).
pub fn parse_csv(text: &str, source_name: &str) -> Result<Trajectory> {
    let mut times = Vec::new();
    let mut positions = Vec::new();
    let mut orientations = Vec::new();
    let mut header_seen = false;
    let mut previous_time: Option<(f64, usize)> = None;
    for record in crate::io::csv_records(text) {
        let (line_no, line, fields) = (record.line, record.text, record.fields);
        if !header_seen {
            if fields != HEADER {
                return Err(Error::parse(
                    source_name,
                    line_no,
                    format!("expected the header `{}`, found `{line}`", HEADER.join(",")),
                ));
            }
            header_seen = true;
            continue;
        }
        if fields.len() != HEADER.len() {
            return Err(Error::parse(
                source_name,
                line_no,
                format!(
                    "{} columns, expected {} ({})",
                    fields.len(),
                    HEADER.len(),
                    HEADER.join(",")
                ),
            ));
        }
        let mut v = [0.0; 8];
        for (k, field) in fields.iter().enumerate() {
            v[k] = crate::io::parse_csv_number(source_name, line_no, HEADER[k], field)?;
        }
        if let Some((t_prev, line_prev)) = previous_time {
            if v[0] <= t_prev {
                return Err(Error::parse(
                    source_name,
                    line_no,
                    format!(
                        "time {} s is not after {t_prev} s on line {line_prev}; times must strictly increase",
                        v[0]
                    ),
                ));
            }
        }
        previous_time = Some((v[0], line_no));
        crate::io::ensure_position_in_range(&format!("{source_name}:{line_no}"), &v[1..4])?;
        let q = crate::io::unit_quaternion([v[4], v[5], v[6], v[7]]).map_err(
            |norm| {
                Error::parse(
                    source_name,
                    line_no,
                    format!(
                        "quaternion (qw,qx,qy,qz) has norm {norm:.6}, more than {QUAT_NORM_TOL} from 1; \
                         write unit quaternions in w,x,y,z order"
                    ),
                )
            },
        )?;
        times.push(v[0]);
        positions.push(Vector3::new(v[1], v[2], v[3]));
        orientations.push(q);
    }
    if !header_seen {
        return Err(Error::parse(
            source_name,
            0,
            format!(
                "empty file; expected the header `{}` and at least {MIN_SAMPLES} samples",
                HEADER.join(",")
            ),
        ));
    }
    if times.len() < MIN_SAMPLES {
        return Err(Error::parse(
            source_name,
            0,
            format!(
                "{} samples; a demonstration needs at least {MIN_SAMPLES}",
                times.len()
            ),
        ));
    }
    Trajectory::new(times, positions, Some(orientations))
}

/// Reads and parses a demonstration CSV file (see [`parse_csv`]).
///
/// # Errors
/// [`Error::Io`] when the file cannot be read, otherwise those of [`parse_csv`].
pub fn load_csv(path: &Path) -> Result<Trajectory> {
    let text = crate::io::read_text(path)?;
    parse_csv(&text, &path.display().to_string())
}

/// Formats a trajectory as CSV: `t,x,y,z,qw,qx,qy,qz` (or `t,x,y,z` without orientations).
pub fn to_csv(trajectory: &Trajectory) -> String {
    use std::fmt::Write;
    let mut out = String::with_capacity(80 * (trajectory.len() + 1));
    match &trajectory.orientations {
        Some(_) => out.push_str(&HEADER.join(",")),
        None => out.push_str(&HEADER[..4].join(",")),
    }
    out.push('\n');
    for (i, (t, p)) in trajectory
        .times_s
        .iter()
        .zip(&trajectory.positions)
        .enumerate()
    {
        let _ = write!(out, "{t:.6},{:.9},{:.9},{:.9}", p.x, p.y, p.z);
        if let Some(o) = &trajectory.orientations {
            let q = o[i].quaternion();
            let _ = write!(out, ",{:.9},{:.9},{:.9},{:.9}", q.w, q.i, q.j, q.k);
        }
        out.push('\n');
    }
    out
}

/// Writes a trajectory CSV atomically (see [`to_csv`]).
///
/// # Errors
/// [`Error::Io`] when the file cannot be written.
pub fn write_csv(path: &Path, trajectory: &Trajectory) -> Result<()> {
    crate::io::write_atomic(path, to_csv(trajectory).as_bytes())
}

/// Parses a 4×4 homogeneous camera → base transform (`p_base = T p_camera`).
///
/// Two formats, told apart by the first non-blank character: JSON, a nested array of 4 rows
/// `[[r00,r01,r02,tx],[…],[…],[0,0,0,1]]`; or CSV, 4 lines of 4 comma-separated numbers (blank lines
/// and `#` comments skipped). The rotation block must be orthonormal with determinant +1 and the
/// last row `0,0,0,1`, each within [`RIGID_TOL`].
///
/// # Errors
/// [`Error::Parse`] naming the line (CSV) or the row (JSON) that is malformed or not rigid.
pub fn parse_camera_to_base(text: &str, source_name: &str) -> Result<Isometry3<f64>> {
    let mut m = Matrix4::<f64>::zeros();
    if text.trim_start().starts_with('[') {
        let rows: Vec<Vec<f64>> = serde_json::from_str(text).map_err(|e| {
            Error::parse(
                source_name,
                e.line(),
                format!("expected a JSON array of 4 rows of 4 numbers: {e}"),
            )
        })?;
        if rows.len() != 4 {
            return Err(Error::parse(
                source_name,
                0,
                format!("{} rows, expected 4 rows of 4 numbers", rows.len()),
            ));
        }
        for (r, row) in rows.iter().enumerate() {
            if row.len() != 4 || !row.iter().all(|v| v.is_finite()) {
                return Err(Error::parse(
                    source_name,
                    0,
                    format!("row {} must hold 4 finite numbers", r + 1),
                ));
            }
            m.set_row(r, &Vector4::from_column_slice(row).transpose());
        }
    } else {
        let mut r = 0;
        for record in crate::io::csv_records(text) {
            let line_no = record.line;
            if r == 4 {
                return Err(Error::parse(
                    source_name,
                    line_no,
                    "more than 4 rows; a 4×4 matrix is expected",
                ));
            }
            let values: Vec<f64> = record
                .fields
                .iter()
                .map(|s| s.parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| {
                    Error::parse(source_name, line_no, "expected 4 comma-separated numbers")
                })?;
            if values.len() != 4 || !values.iter().all(|v| v.is_finite()) {
                return Err(Error::parse(
                    source_name,
                    line_no,
                    "expected 4 finite comma-separated numbers",
                ));
            }
            m.set_row(r, &Vector4::from_column_slice(&values).transpose());
            r += 1;
        }
        if r != 4 {
            return Err(Error::parse(
                source_name,
                0,
                format!("{r} rows, expected 4 rows of 4 numbers"),
            ));
        }
    }
    rigid_from_matrix(&m, source_name)
}

/// Reads a camera → base transform file (see [`parse_camera_to_base`]).
///
/// # Errors
/// [`Error::Io`] when unreadable, otherwise those of [`parse_camera_to_base`].
pub fn load_camera_to_base(path: &Path) -> Result<Isometry3<f64>> {
    let text = crate::io::read_text(path)?;
    parse_camera_to_base(&text, &path.display().to_string())
}

fn rigid_from_matrix(m: &Matrix4<f64>, source_name: &str) -> Result<Isometry3<f64>> {
    let last = m.row(3);
    if (last - Vector4::new(0.0, 0.0, 0.0, 1.0).transpose()).amax() > RIGID_TOL {
        return Err(Error::parse(source_name, 0, "row 4 must be 0,0,0,1"));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let orthonormality = (r.transpose() * r - Matrix3::identity()).amax();
    if orthonormality > RIGID_TOL || r.determinant() < 0.0 {
        return Err(Error::parse(
            source_name,
            0,
            format!(
                "the 3×3 rotation block is not a rotation (|RᵀR − I| = {orthonormality:.2e}, det = {:.6}); \
                 give a rigid camera → base transform",
                r.determinant()
            ),
        ));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let translation = Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    Ok(Isometry3::from_parts(translation, rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_csv(n: usize) -> String {
        let mut s = String::from("t,x,y,z,qw,qx,qy,qz\n");
        for i in 0..n {
            s.push_str(&format!(
                "{},{},0,0.1,0,1,0,0\n",
                i as f64 * 0.1,
                i as f64 * 0.01
            ));
        }
        s
    }

    #[test]
    fn positions_beyond_100_m_are_refused_naming_the_line() {
        let mut text = sample_csv(12);
        text.push_str("2.0,1e308,0,0.1,1,0,0,0\n");
        let e = parse_csv(&text, "d.csv").unwrap_err().to_string();
        assert!(e.contains("d.csv:14") && e.contains("x = 1e308"), "{e}");
        // Four-decimal quaternions (norm 0.99999) are normalised, not refused.
        let mut text = sample_csv(12);
        text.push_str("2.0,0.3,0,0.1,0.7071,0.7071,0,0\n");
        let q = parse_csv(&text, "d.csv").unwrap().orientations.unwrap()[12];
        assert!((q.into_inner().norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn round_trip_through_text_keeps_values() {
        let tr = parse_csv(&sample_csv(12), "s").unwrap();
        let back = parse_csv(&to_csv(&tr), "s").unwrap();
        assert_eq!(tr.len(), back.len());
        for (a, b) in tr.positions.iter().zip(&back.positions) {
            assert!((a - b).norm() < 1e-9);
        }
    }

    #[test]
    fn camera_transform_in_both_formats_agree() {
        let csv = "0,-1,0,0.5\n1,0,0,0.1\n0,0,1,0.2\n0,0,0,1\n";
        let json = "[[0,-1,0,0.5],[1,0,0,0.1],[0,0,1,0.2],[0,0,0,1]]";
        let a = parse_camera_to_base(csv, "c").unwrap();
        let b = parse_camera_to_base(json, "j").unwrap();
        let p = nalgebra::Point3::new(1.0, 0.0, 0.0);
        assert!((a * p - b * p).norm() < 1e-12);
        assert!((a * p - nalgebra::Point3::new(0.5, 1.1, 0.2)).norm() < 1e-12);
    }

    #[test]
    fn non_rigid_transform_is_rejected() {
        let e = parse_camera_to_base("2,0,0,0\n0,1,0,0\n0,0,1,0\n0,0,0,1\n", "c").unwrap_err();
        assert!(e.to_string().contains("rotation"), "{e}");
        let e = parse_camera_to_base("1,0,0,0\n0,1,0,0\n0,0,1,0\n", "c").unwrap_err();
        assert!(e.to_string().contains("3 rows"), "{e}");
    }
}
