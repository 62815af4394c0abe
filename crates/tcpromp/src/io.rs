//! File helpers shared by every stage: atomic writes, so that no reader ever sees a partial result
//! file that looks complete; reading; the one CSV record reader ([`csv_records`]); the number and
//! quaternion fields every input format parses.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q = (w, x, y, z) | `wxyz` | a quaternion as files write it, scalar first |
//! | ‖q‖ | [`UNIT_QUATERNION_TOLERANCE`] | how far from 1 an input quaternion's norm may be |
//! | p | [`MAX_POSITION_M`] | the largest position coordinate an input may hold (m) |
//!
//! One quaternion rule for every input (`ik --pose`, scene files, demonstration and tool CSVs,
//! command-line orientations): a quaternion whose norm is within [`UNIT_QUATERNION_TOLERANCE`] of 1
//! is normalised, any other is refused ([`unit_quaternion`]). Four-decimal values such as
//! `0.7071,0.7071,0,0` (norm 0.99999) are therefore accepted everywhere.

use crate::{Error, Result};
use nalgebra::{Quaternion, UnitQuaternion};
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed and synced,
/// then renamed over the target.
///
/// # Errors
/// [`Error::Io`] when the folder is missing or not writable.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io_err = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let file_name = path.file_name().ok_or_else(|| {
        Error::invalid(
            "output path",
            format!("{} has no file name", path.display()),
        )
    })?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        file_name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io_err)
}

/// Reads a whole text file.
///
/// # Errors
/// [`Error::Io`] naming the file.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// One record of a CSV file: its 1-based line number, the trimmed line and its fields.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CsvRecord<'a> {
    /// 1-based line number in the file (for errors).
    pub line: usize,
    /// The line, trimmed.
    pub text: &'a str,
    /// The comma-separated fields, each trimmed.
    pub fields: Vec<&'a str>,
}

/// The records of a CSV text: the one CSV reader of every format (joint trajectories,
/// demonstration and tool-pose CSVs, the camera → base matrix). Blank lines and lines starting
/// with `#` are skipped; fields are split at `,` and trimmed. There is no quoting: every CSV the
/// project reads holds numbers and a fixed header (ARCHITECTURE.md says why this is not the
/// `csv` crate).
pub fn csv_records(text: &str) -> impl Iterator<Item = CsvRecord<'_>> {
    text.lines().enumerate().filter_map(|(index, raw)| {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            None
        } else {
            Some(CsvRecord {
                line: index + 1,
                text: line,
                fields: line.split(',').map(str::trim).collect(),
            })
        }
    })
}

/// Parses one CSV field as a finite number; `column` names the field in errors.
///
/// # Errors
/// [`Error::Parse`] at `source_name:line` when the field is not a number or is NaN/∞.
pub fn parse_csv_number(source_name: &str, line: usize, column: &str, field: &str) -> Result<f64> {
    let v: f64 = field.parse().map_err(|_| {
        Error::parse(
            source_name,
            line,
            format!("column {column} ({field:?}) is not a number"),
        )
    })?;
    if !v.is_finite() {
        return Err(Error::parse(
            source_name,
            line,
            format!("column {column} is not finite ({field})"),
        ));
    }
    Ok(v)
}

/// How far an input quaternion's norm may be from 1 before it is refused; within it, the
/// quaternion is normalised. 1e-3 accepts values written to four decimals (0.7071 for √½ gives a
/// norm of 0.99999) and still refuses a mistyped or missing component, which moves the norm by
/// far more.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-3;

/// The largest absolute position coordinate (m) an input may hold: a robot cell is a few metres,
/// so a coordinate beyond 100 m is a unit or typing mistake (mm for m, 1e308), refused before any
/// work rather than carried through as a number that overflows later.
pub const MAX_POSITION_M: f64 = 100.0;

/// The one quaternion rule of every input: the unit quaternion of `w, x, y, z` values whose norm
/// is within [`UNIT_QUATERNION_TOLERANCE`] of 1 (then normalised). Callers check finiteness first
/// and word their own error from the norm.
///
/// # Errors
/// The norm, when it differs from 1 by more than [`UNIT_QUATERNION_TOLERANCE`].
pub fn unit_quaternion(wxyz: [f64; 4]) -> std::result::Result<UnitQuaternion<f64>, f64> {
    unit_quaternion_wxyz(wxyz, UNIT_QUATERNION_TOLERANCE)
}

/// Checks that every coordinate of a position is within ±[`MAX_POSITION_M`]; `what` names the
/// position in the error (a file and line, an option).
///
/// # Errors
/// [`Error::InvalidInput`] naming the first coordinate out of range.
pub fn ensure_position_in_range(what: &str, position: &[f64]) -> Result<()> {
    const AXES: [&str; 3] = ["x", "y", "z"];
    match position
        .iter()
        .position(|v| v.is_nan() || v.abs() > MAX_POSITION_M)
    {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            what,
            format!(
                "{} = {} m is beyond ±{MAX_POSITION_M} m; positions are in metres in the robot \
                 base frame",
                AXES.get(i).copied().unwrap_or("coordinate"),
                readable(position[i])
            ),
        )),
    }
}

/// A number as a person reads it: plain for ordinary magnitudes, exponent form (1e308) for huge
/// or tiny ones.
fn readable(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The unit quaternion of `w, x, y, z` values whose norm is within `tolerance` of 1 (they are
/// then normalised). Inputs use [`unit_quaternion`], the one rule; this form is for callers that
/// check a quaternion they computed themselves.
///
/// # Errors
/// The norm, when it differs from 1 by more than `tolerance`.
pub fn unit_quaternion_wxyz(
    wxyz: [f64; 4],
    tolerance: f64,
) -> std::result::Result<UnitQuaternion<f64>, f64> {
    let [w, x, y, z] = wxyz;
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if (norm - 1.0).abs() > tolerance {
        return Err(norm);
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_records_skip_blanks_and_comments_and_keep_line_numbers() {
        let text = "# comment\n\nt, q1 ,q2\r\n  \n0,1,2\n#x\n1,,3\n";
        let r: Vec<CsvRecord<'_>> = csv_records(text).collect();
        assert_eq!(r.len(), 3);
        assert_eq!((r[0].line, r[0].fields.clone()), (3, vec!["t", "q1", "q2"]));
        assert_eq!((r[1].line, r[1].text), (5, "0,1,2"));
        assert_eq!((r[2].line, r[2].fields.clone()), (7, vec!["1", "", "3"]));
    }

    #[test]
    fn atomic_write_replaces_content_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "second");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "left {names:?}");
    }

    #[test]
    #[allow(clippy::approx_constant)] // 0.7071: √½ as a person types it, on purpose
    fn numbers_and_quaternions_are_checked_with_their_place() {
        assert!((parse_csv_number("f.csv", 3, "x", " 0.5".trim()).unwrap() - 0.5).abs() < 1e-15);
        let e = parse_csv_number("f.csv", 3, "x", "abc")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.csv:3:") && e.contains("column x"), "{e}");
        let e = parse_csv_number("f.csv", 4, "y", "NaN")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.csv:4:") && e.contains("not finite"), "{e}");
        let q = unit_quaternion_wxyz([0.0, 1.0005, 0.0, 0.0], 1e-3).unwrap();
        assert!((q.into_inner().norm() - 1.0).abs() < 1e-12 && (q.i - 1.0).abs() < 1e-12);
        let norm = unit_quaternion_wxyz([1.0, 1.0, 0.0, 0.0], 1e-3).unwrap_err();
        assert!((norm - 2f64.sqrt()).abs() < 1e-12);
        // The one input rule: four-decimal √½ is accepted and normalised, 1.002 is refused.
        let q = unit_quaternion([0.7071, 0.7071, 0.0, 0.0]).unwrap();
        assert!((q.into_inner().norm() - 1.0).abs() < 1e-15);
        assert!((unit_quaternion([1.002, 0.0, 0.0, 0.0]).unwrap_err() - 1.002).abs() < 1e-15);
    }

    #[test]
    fn positions_beyond_100_m_are_named() {
        ensure_position_in_range("p", &[0.3, -100.0, 99.9]).unwrap();
        let e = ensure_position_in_range("demo.csv:3", &[1e308, 0.0, 0.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("demo.csv:3") && e.contains("x = 1e308"), "{e}");
        let e = ensure_position_in_range("p", &[0.0, 0.0, -150.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("z = -150"), "{e}");
        assert!(ensure_position_in_range("p", &[f64::NAN]).is_err());
    }

    #[test]
    fn write_into_missing_folder_is_an_error_naming_the_file() {
        let err = write_atomic(Path::new("/nonexistent-folder-xyz/out.json"), b"x").unwrap_err();
        assert!(err.to_string().contains("out.json"), "{err}");
        assert!(
            std::error::Error::source(&err).is_some(),
            "the OS reason is kept as the source"
        );
    }
}
