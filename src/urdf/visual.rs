//! The `<visual>` elements of a URDF, for drawing: each one's shape, its pose in its link's
//! frame and its colour. They play no part in the dynamics or the kill queries (those use
//! the `<collision>` elements).

use super::{RobotModel, mesh};
use crate::error::{Error, Result};
use parry3d::math::{Pose, Rotation, Vector};
use parry3d::shape::SharedShape;
use rapier3d_urdf::urdf_rs;

/// Colour of a visual without a material colour (RGBA).
pub const DEFAULT_COLOR: [u8; 4] = [170, 170, 178, 255];

/// One drawable piece of a link.
#[derive(Clone)]
pub struct Visual {
    /// Index of the link among the model's links.
    pub link: usize,
    /// Pose of the shape in the link's frame.
    pub origin: Pose,
    /// The geometry (a mesh file becomes one triangle mesh per sub-mesh).
    pub shape: SharedShape,
    /// RGBA, from the element's material or the robot's material of that name.
    pub color: [u8; 4],
}

/// The visual elements of every link, in file order.
pub fn visuals(model: &RobotModel) -> Result<Vec<Visual>> {
    if let Some(first) = model.missing_visuals.first() {
        return Err(Error::input(format!(
            "a recording draws the robot's visual meshes, and {} cannot be used: {first}",
            model.missing_visuals.len()
        )));
    }
    let robot = &model.robot;
    let mut out = Vec::new();
    for (link, l) in robot.links.iter().enumerate() {
        for v in &l.visual {
            let origin = urdf_pose(&v.origin);
            let color = v
                .material
                .as_ref()
                .and_then(|m| {
                    m.color.as_ref().map(|c| c.rgba.0).or_else(|| {
                        robot
                            .materials
                            .iter()
                            .find(|r| r.name == m.name)
                            .and_then(|r| r.color.as_ref().map(|c| c.rgba.0))
                    })
                })
                .map_or(DEFAULT_COLOR, |c| {
                    c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8)
                });
            let mut push = |shape: SharedShape, local: Pose| {
                out.push(Visual {
                    link,
                    origin: origin * local,
                    shape,
                    color,
                });
            };
            match &v.geometry {
                urdf_rs::Geometry::Box { size } => {
                    let h = size.0.map(|s| s as f32 / 2.0);
                    push(SharedShape::cuboid(h[0], h[1], h[2]), Pose::IDENTITY);
                }
                // parry's cylinders and capsules stand on y, URDF's on z.
                urdf_rs::Geometry::Cylinder { radius, length } => push(
                    SharedShape::cylinder(*length as f32 / 2.0, *radius as f32),
                    Pose::from_rotation(Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2)),
                ),
                urdf_rs::Geometry::Capsule { radius, length } => push(
                    SharedShape::capsule_z(*length as f32 / 2.0, *radius as f32),
                    Pose::IDENTITY,
                ),
                urdf_rs::Geometry::Sphere { radius } => {
                    push(SharedShape::ball(*radius as f32), Pose::IDENTITY)
                }
                // The loader resolved every filename to the file found and checked it loads.
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
                    let path = std::path::Path::new(filename);
                    for t in mesh::load(path, scale, &l.name, &model.path)? {
                        let vertices = t.vertices.iter().map(|v| Vector::from_array(*v)).collect();
                        let shape = SharedShape::trimesh(vertices, t.faces).map_err(|e| {
                            Error::input(format!(
                                "{}: link `{}`: visual mesh {filename}: {e}",
                                model.path.display(),
                                l.name
                            ))
                        })?;
                        push(shape, Pose::IDENTITY);
                    }
                }
            }
        }
    }
    Ok(out)
}

/// A URDF `<origin xyz rpy>`: rotation about fixed x, then y, then z.
fn urdf_pose(p: &urdf_rs::Pose) -> Pose {
    let [x, y, z] = p.xyz.0.map(|v| v as f32);
    let [r, pi, ya] = p.rpy.0.map(|v| v as f32);
    let rotation = Rotation::from_rotation_z(ya)
        * Rotation::from_rotation_y(pi)
        * Rotation::from_rotation_x(r);
    Pose::from_parts(Vector::new(x, y, z), rotation)
}
