//! The scene file format (TOML): the raw entries as written, and their resolution into a
//! [`Scene`] in the world frame: table-frame entries moved into the world, every value checked
//! (finite, positive radii and extents, ordered ranges, unit quaternions), errors naming the entry.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | T_table | `Resolver::table` | pose of the table frame in the world frame |
//! | (R, t) | `frame` | the frame an entry is written in (world or table) |
//! | n · x ≤ c | `local` | a wall in its own frame, before it is moved into the world |

use super::{RobotSpec, Scene, TaskPose};
use crate::geometry::{Cuboid, Cylinder, Obstacle, Sphere, Wall};
use crate::{Error, Result};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    name: Option<String>,
    robot: Option<String>,
    table: Option<RawPose>,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
    #[serde(default)]
    walls: Vec<RawWall>,
    start: Option<RawPose>,
    end: Option<RawPose>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
enum FrameName {
    #[default]
    World,
    Table,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    #[serde(default)]
    frame: FrameName,
    position: [f64; 3],
    quaternion_wxyz: Option<[f64; 4]>,
}

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum RawObstacle {
    Cylinder {
        #[serde(default)]
        frame: FrameName,
        x: f64,
        y: f64,
        z_min: Option<f64>,
        z_max: Option<f64>,
        radius: f64,
    },
    Sphere {
        #[serde(default)]
        frame: FrameName,
        center: [f64; 3],
        radius: f64,
    },
    Box {
        #[serde(default)]
        frame: FrameName,
        center: [f64; 3],
        half_extents: [f64; 3],
        quaternion_wxyz: Option<[f64; 4]>,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWall {
    #[serde(default)]
    frame: FrameName,
    axis: Option<String>,
    min: Option<f64>,
    max: Option<f64>,
    normal: Option<[f64; 3]>,
    offset: Option<f64>,
}

/// Resolves frames and checks values while converting a raw scene.
struct Resolver<'a> {
    source: &'a str,
    table: Option<Isometry3<f64>>,
}

impl Resolver<'_> {
    fn err(&self, what: &str, message: String) -> Error {
        Error::invalid(format!("{} in {}", what, self.source), message)
    }

    fn frame(&self, frame: FrameName, what: &str) -> Result<Isometry3<f64>> {
        match (frame, self.table) {
            (FrameName::World, _) => Ok(Isometry3::identity()),
            (FrameName::Table, Some(t)) => Ok(t),
            (FrameName::Table, None) => Err(self.err(
                what,
                "frame = \"table\" needs a [table] section giving the table frame's pose".into(),
            )),
        }
    }

    fn finite(&self, what: &str, values: &[f64]) -> Result<()> {
        if values.iter().any(|v| !v.is_finite()) {
            return Err(self.err(what, format!("values {values:?} must be finite")));
        }
        Ok(())
    }

    /// A finite position within ±[`crate::io::MAX_POSITION_M`].
    fn position(&self, what: &str, values: &[f64]) -> Result<()> {
        self.finite(what, values)?;
        crate::io::ensure_position_in_range(&format!("{what} in {}", self.source), values)
    }

    fn positive(&self, what: &str, v: f64) -> Result<()> {
        if !(v.is_finite() && v > 0.0) {
            return Err(self.err(what, format!("{v} must be a positive finite number")));
        }
        Ok(())
    }

    fn quaternion(&self, what: &str, q: Option<[f64; 4]>) -> Result<UnitQuaternion<f64>> {
        let Some(q) = q else {
            return Ok(UnitQuaternion::identity());
        };
        self.finite(what, &q)?;
        crate::io::unit_quaternion(q).map_err(|norm| {
            self.err(
                what,
                format!(
                    "quaternion_wxyz {q:?} has norm {norm:.6}; give a unit quaternion (w, x, y, z)"
                ),
            )
        })
    }

    fn pose(&self, what: &str, raw: &RawPose) -> Result<TaskPose> {
        self.position(what, &raw.position)?;
        let frame = self.frame(raw.frame, what)?;
        let local = Isometry3::from_parts(
            Translation3::from(Vector3::from(raw.position)),
            self.quaternion(what, raw.quaternion_wxyz)?,
        );
        let world = frame * local;
        Ok(TaskPose {
            position: world.translation.vector,
            orientation: world.rotation,
        })
    }

    fn obstacle(&self, i: usize, raw: &RawObstacle) -> Result<Obstacle> {
        let what = format!("obstacles[{i}]");
        match raw {
            RawObstacle::Cylinder {
                frame,
                x,
                y,
                z_min,
                z_max,
                radius,
            } => {
                let z_min = z_min.unwrap_or(f64::NEG_INFINITY);
                let z_max = z_max.unwrap_or(f64::INFINITY);
                self.position(&what, &[*x, *y])?;
                self.positive(&format!("{what}.radius"), *radius)?;
                if z_min.is_nan() || z_max.is_nan() || z_min >= z_max {
                    return Err(
                        self.err(&what, format!("z_min {z_min} must be below z_max {z_max}"))
                    );
                }
                let f = self.frame(*frame, &what)?;
                if (f.rotation * Vector3::z() - Vector3::z()).norm() > 1e-9 {
                    return Err(self.err(
                        &what,
                        "a cylinder is vertical: its frame may only rotate about z".into(),
                    ));
                }
                let c = f * nalgebra::Point3::new(*x, *y, 0.0);
                Ok(Obstacle::Cylinder(Cylinder {
                    x: c.x,
                    y: c.y,
                    z_min: z_min + c.z,
                    z_max: z_max + c.z,
                    radius: *radius,
                }))
            }
            RawObstacle::Sphere {
                frame,
                center,
                radius,
            } => {
                self.position(&what, center)?;
                self.positive(&format!("{what}.radius"), *radius)?;
                let c = self.frame(*frame, &what)? * nalgebra::Point3::from(Vector3::from(*center));
                Ok(Obstacle::Sphere(Sphere {
                    center: c.coords,
                    radius: *radius,
                }))
            }
            RawObstacle::Box {
                frame,
                center,
                half_extents,
                quaternion_wxyz,
            } => {
                self.position(&what, center)?;
                for (k, h) in half_extents.iter().enumerate() {
                    self.positive(&format!("{what}.half_extents[{k}]"), *h)?;
                }
                let f = self.frame(*frame, &what)?;
                let local = Isometry3::from_parts(
                    Translation3::from(Vector3::from(*center)),
                    self.quaternion(&what, *quaternion_wxyz)?,
                );
                let world = f * local;
                Ok(Obstacle::Box(Cuboid {
                    center: world.translation.vector,
                    half_extents: Vector3::from(*half_extents),
                    rotation: world.rotation,
                }))
            }
        }
    }

    fn walls(&self, i: usize, raw: &RawWall) -> Result<Vec<Wall>> {
        let what = format!("walls[{i}]");
        let frame = self.frame(raw.frame, &what)?;
        let mut local: Vec<(Vector3<f64>, f64)> = Vec::new();
        match (&raw.axis, raw.normal) {
            (Some(axis), None) => {
                if raw.offset.is_some() {
                    return Err(self.err(
                        &what,
                        "give either axis with min/max, or normal with offset".into(),
                    ));
                }
                let e = match axis.as_str() {
                    "x" => Vector3::x(),
                    "y" => Vector3::y(),
                    "z" => Vector3::z(),
                    other => {
                        return Err(self.err(
                            &what,
                            format!("axis {other:?} must be \"x\", \"y\" or \"z\""),
                        ));
                    }
                };
                if raw.min.is_none() && raw.max.is_none() {
                    return Err(self.err(&what, "an axis wall needs min, max or both".into()));
                }
                if let Some(min) = raw.min {
                    self.finite(&what, &[min])?;
                    local.push((-e, -min));
                }
                if let Some(max) = raw.max {
                    self.finite(&what, &[max])?;
                    local.push((e, max));
                }
                if let (Some(min), Some(max)) = (raw.min, raw.max) {
                    if min >= max {
                        return Err(self.err(&what, format!("min {min} must be below max {max}")));
                    }
                }
            }
            (None, Some(normal)) => {
                if raw.min.is_some() || raw.max.is_some() {
                    return Err(self.err(
                        &what,
                        "give either axis with min/max, or normal with offset".into(),
                    ));
                }
                let offset = raw
                    .offset
                    .ok_or_else(|| self.err(&what, "a normal wall needs offset".into()))?;
                self.finite(&what, &normal)?;
                self.finite(&what, &[offset])?;
                let n = Vector3::from(normal);
                let norm = n.norm();
                if norm < 1e-12 {
                    return Err(self.err(&what, "normal must not be zero".into()));
                }
                local.push((n / norm, offset / norm));
            }
            _ => {
                return Err(self.err(
                    &what,
                    "give either axis with min/max, or normal with offset".into(),
                ));
            }
        }
        // n·x_local ≤ c with x_local = F⁻¹ x_world  ⇒  (R n)·x_world ≤ c + (R n)·t.
        Ok(local
            .into_iter()
            .map(|(n, c)| {
                let nw = frame.rotation * n;
                Wall {
                    normal: nw,
                    offset: c + nw.dot(&frame.translation.vector),
                }
            })
            .collect())
    }
}

impl Scene {
    /// Parses a scene from TOML text; `source_name` names it in errors, `base_dir` resolves a
    /// relative URDF path.
    ///
    /// # Errors
    /// [`Error::Parse`] for an empty file, and with the line for malformed TOML or unknown fields;
    /// [`Error::InvalidInput`]
    /// naming the entry for bad values (non-positive radius, NaN, reversed ranges, a table frame
    /// used without `[table]`, a non-unit quaternion).
    pub fn from_toml_str(text: &str, source_name: &str, base_dir: &Path) -> Result<Scene> {
        let has_content = text.lines().any(|l| {
            let l = l.trim();
            !l.is_empty() && !l.starts_with('#')
        });
        if !has_content {
            return Err(Error::parse(
                source_name,
                0,
                "the scene file is empty; give at least a robot, obstacles or walls \
                 (see the scene format in scenes/README.md)",
            ));
        }
        let raw: RawScene = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].lines().count().max(1))
                .unwrap_or(0);
            Error::parse(source_name, line, e.message().to_string())
        })?;
        let mut r = Resolver {
            source: source_name,
            table: None,
        };
        if let Some(t) = &raw.table {
            if t.frame != FrameName::World {
                return Err(r.err(
                    "table",
                    "the table frame is given in the world frame".into(),
                ));
            }
            let p = r.pose("table", t)?;
            r.table = Some(Isometry3::from_parts(
                Translation3::from(p.position),
                p.orientation,
            ));
        }
        let robot = match raw.robot.as_deref() {
            None | Some("xarm7") => RobotSpec::Builtin("xarm7".into()),
            Some(s) if s.ends_with(".urdf") => {
                let p = Path::new(s);
                RobotSpec::Urdf(if p.is_absolute() {
                    p.to_path_buf()
                } else {
                    base_dir.join(p)
                })
            }
            Some(other) => {
                return Err(r.err(
                    "robot",
                    format!("{other:?} is neither a built-in robot (\"xarm7\") nor a .urdf file"),
                ));
            }
        };
        let obstacles = raw
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| r.obstacle(i, o))
            .collect::<Result<Vec<_>>>()?;
        let mut walls = Vec::new();
        for (i, w) in raw.walls.iter().enumerate() {
            walls.extend(r.walls(i, w)?);
        }
        let start = raw.start.as_ref().map(|p| r.pose("start", p)).transpose()?;
        let end = raw.end.as_ref().map(|p| r.pose("end", p)).transpose()?;
        Ok(Scene {
            name: raw.name.unwrap_or_else(|| source_name.to_string()),
            robot,
            table: r.table,
            obstacles,
            walls,
            start,
            end,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Scene> {
        Scene::from_toml_str(text, "test.toml", Path::new("."))
    }

    const SCENE: &str = r#"
name = "t"
[table]
position = [0.0, -0.4, 0.0]
[[obstacles]]
type = "cylinder"
frame = "table"
x = 0.4
y = 0.4
z_min = 0.0
z_max = 0.2
radius = 0.03623
[[walls]]
frame = "table"
axis = "y"
min = 0.1
max = 0.7
[start]
position = [0.25, 0.0, 0.1]
quaternion_wxyz = [0.0, 1.0, 0.0, 0.0]
"#;

    #[test]
    fn table_frame_shapes_and_walls_resolve_into_the_world() {
        let s = parse(SCENE).unwrap();
        let Obstacle::Cylinder(c) = s.obstacles[0] else {
            panic!("not a cylinder")
        };
        assert!((c.x - 0.4).abs() < 1e-12 && c.y.abs() < 1e-12, "{c:?}");
        assert_eq!(s.walls.len(), 2);
        // table y ≥ 0.1 is world y ≥ -0.3: the wall -y ≤ 0.3; table y ≤ 0.7 is world y ≤ 0.3.
        let lower = s.walls[0];
        assert!(
            (lower.normal + Vector3::y()).norm() < 1e-12 && (lower.offset - 0.3).abs() < 1e-12,
            "{lower:?}"
        );
        let upper = s.walls[1];
        assert!(
            (upper.normal - Vector3::y()).norm() < 1e-12 && (upper.offset - 0.3).abs() < 1e-12,
            "{upper:?}"
        );
        let start = s.start.unwrap();
        assert!((start.orientation * Vector3::z() + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn bad_scenes_give_one_clear_error() {
        let cases = [
            (
                "[[obstacles]]\ntype = \"cylinder\"\nx = 0.1\ny = 0.2\nradius = -1.0\n",
                "radius",
            ),
            ("[[obstacles]]\ntype = \"cone\"\nx = 0.1\n", "test.toml:"),
            (
                "[[obstacles]]\ntype = \"sphere\"\ncenter = [0, 0, 0]\nradius = 0.1\nfrme = \"world\"\n",
                "frme",
            ),
            (
                "[[obstacles]]\ntype = \"sphere\"\nframe = \"table\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.1\n",
                "[table]",
            ),
            ("[[walls]]\naxis = \"w\"\nmin = 0.0\n", "axis"),
            ("[[walls]]\naxis = \"y\"\nmin = 0.5\nmax = 0.1\n", "below"),
            (
                "[[walls]]\nnormal = [0.0, 0.0, 0.0]\noffset = 1.0\n",
                "zero",
            ),
            ("[start]\nposition = [0.0, 0.0, nan]\n", "finite"),
            (
                "[start]\nposition = [1e308, 0.0, 0.1]\n",
                "x = 1e308 m is beyond",
            ),
            (
                "[[obstacles]]\ntype = \"sphere\"\ncenter = [0.0, 0.0, 250.0]\nradius = 0.1\n",
                "obstacles[0] in test.toml",
            ),
            (
                "[start]\nposition = [0.0, 0.0, 0.1]\nquaternion_wxyz = [1.0, 1.0, 0.0, 0.0]\n",
                "norm",
            ),
            ("robot = \"ur5\"\n", "built-in"),
            ("name = \n", "test.toml:1"),
        ];
        for (text, needle) in cases {
            let e = parse(text).expect_err(text).to_string();
            assert!(e.contains(needle), "for {text:?}: {e}");
        }
    }
}
