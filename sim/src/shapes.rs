//! Collision and visual shapes of static and moving objects.

use rapier3d::prelude::{ColliderBuilder, SharedShape};
use serde::{Deserialize, Serialize};

use crate::convert::to_vec3;
use crate::error::SimError;
use crate::mesh_file::MeshData;

/// A shape as a scenario describes it. Lengths in metres; cylinders and capsules stand on
/// their local +Z axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ShapeSpec {
    /// A box given by its half extents along local x, y, z.
    Box {
        /// Half extents, metres.
        half_extents_m: [f64; 3],
    },
    /// A cylinder along local +Z.
    Cylinder {
        /// Radius, metres.
        radius_m: f64,
        /// Half of the height, metres.
        half_height_m: f64,
    },
    /// A ball.
    Ball {
        /// Radius, metres.
        radius_m: f64,
    },
    /// A capsule along local +Z.
    Capsule {
        /// Radius, metres.
        radius_m: f64,
        /// Half of the straight segment, metres.
        half_height_m: f64,
    },
    /// A triangle mesh from a Wavefront OBJ file (path relative to the scenario file).
    Mesh {
        /// The OBJ file.
        path: String,
        /// Uniform scale applied to the file's vertices.
        #[serde(default = "one")]
        scale: f64,
        /// Collide with the convex hull (robust, fast) instead of the triangles.
        #[serde(default)]
        convex: bool,
    },
}

fn one() -> f64 {
    1.0
}

impl ShapeSpec {
    /// The collider for this shape. `mesh` must hold the loaded file for [`ShapeSpec::Mesh`].
    pub fn collider(&self, mesh: Option<&MeshData>) -> Result<ColliderBuilder, SimError> {
        Ok(match self {
            ShapeSpec::Box { half_extents_m: h } => {
                ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
            }
            ShapeSpec::Cylinder {
                radius_m,
                half_height_m,
            } => ColliderBuilder::new(SharedShape::cylinder(
                *half_height_m as f32,
                *radius_m as f32,
            ))
            // rapier's cylinders stand on +Y; ours on +Z.
            .rotation(rapier3d::math::Vector::new(
                std::f32::consts::FRAC_PI_2,
                0.0,
                0.0,
            )),
            ShapeSpec::Ball { radius_m } => ColliderBuilder::ball(*radius_m as f32),
            ShapeSpec::Capsule {
                radius_m,
                half_height_m,
            } => ColliderBuilder::capsule_z(*half_height_m as f32, *radius_m as f32),
            ShapeSpec::Mesh { convex, .. } => {
                let mesh = mesh.ok_or_else(|| SimError::Shape("mesh data not loaded".into()))?;
                let points: Vec<_> = mesh
                    .vertices
                    .iter()
                    .map(|v| to_vec3(&nalgebra::Vector3::from(*v)))
                    .collect();
                if *convex {
                    ColliderBuilder::convex_hull(&points)
                        .ok_or_else(|| SimError::Shape("degenerate convex hull".into()))?
                } else {
                    ColliderBuilder::trimesh(points, mesh.indices.clone())
                        .map_err(|e| SimError::Shape(format!("bad triangle mesh: {e}")))?
                }
            }
        })
    }

    /// Half of the vertical extent when standing upright, metres: where to put the centre
    /// so the object rests on the floor.
    pub fn resting_half_height(&self, mesh: Option<&MeshData>) -> f64 {
        match self {
            ShapeSpec::Box { half_extents_m } => half_extents_m[2],
            ShapeSpec::Cylinder { half_height_m, .. } => *half_height_m,
            ShapeSpec::Ball { radius_m } => *radius_m,
            ShapeSpec::Capsule {
                radius_m,
                half_height_m,
            } => half_height_m + radius_m,
            ShapeSpec::Mesh { .. } => mesh.map_or(0.0, |m| -m.min_z()),
        }
    }
}
