//! What the renderer sees of the physics world: one render instance per visible collider,
//! posed from rapier every frame.
//!
//! [`SceneView::new`] walks the world's tagged colliders once, uploads the meshes they need
//! (unit box, cylinder and sphere shared by all; capsules, convex hulls and triangle meshes
//! one each) and records how each collider maps onto its mesh. [`SceneView::update`] then
//! only rewrites instance poses: no allocation per frame.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::parry::shape::{Compound, TypedShape};
use rapier3d::prelude::ColliderHandle;
use roboloop_render::{
    DirectionalLight, Instance, Lighting, Material, Mesh, MeshId, RenderError, RenderScene,
    Renderer,
};

use crate::appearance::Appearance;
use crate::convert::{from_pose, from_vec3};
use crate::world::SimWorld;

/// A light at infinity, as a scenario describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct LightSpec {
    /// Direction the light travels in, world frame.
    pub travel_direction: [f64; 3],
    /// Linear RGB.
    pub color: [f32; 3],
    /// Intensity multiplier.
    pub intensity: f32,
}

/// The render instances of a world, kept in step with its colliders.
pub struct SceneView {
    /// Per instance: its collider and the fixed transform from collider to mesh frame.
    sources: Vec<(ColliderHandle, Isometry3<f32>)>,
    scene: RenderScene,
}

impl SceneView {
    /// Uploads the meshes of every tagged collider of `world` and builds the scene.
    /// Colliders of shapes the renderer has no mesh for (heightfields, voxels) are skipped
    /// with a warning.
    pub fn new(
        renderer: &mut Renderer,
        world: &SimWorld,
        ambient: [f32; 3],
        lights: &[LightSpec],
    ) -> Result<Self, RenderError> {
        let unit_box = renderer.add_mesh(&Mesh::unit_box())?;
        let unit_cylinder = renderer.add_mesh(&Mesh::unit_cylinder(32))?;
        let unit_sphere = renderer.add_mesh(&Mesh::unit_sphere(12, 24))?;
        let mut sources = Vec::new();
        let mut instances = Vec::new();
        for (index, tag) in world.tags().iter().enumerate() {
            let Some(collider) = world.physics.colliders.get(tag.collider) else {
                continue;
            };
            let identity = Isometry3::identity();
            let (mesh, scale, mesh_from): (MeshId, Vector3<f32>, Isometry3<f32>) = match collider
                .shape()
                .as_typed_shape()
            {
                TypedShape::Cuboid(c) => (unit_box, 2.0 * vec3(c.half_extents), identity),
                TypedShape::Ball(b) => (unit_sphere, Vector3::repeat(2.0 * b.radius), identity),
                TypedShape::Cylinder(c) => (
                    unit_cylinder,
                    Vector3::new(2.0 * c.radius, 2.0 * c.radius, 2.0 * c.half_height),
                    // rapier's cylinders stand on local +Y; the unit mesh on +Z.
                    Isometry3::rotation(Vector3::x() * -std::f32::consts::FRAC_PI_2),
                ),
                TypedShape::RoundCylinder(c) => {
                    // Drawn as the cylinder its rounded edges fit in.
                    let (r, h) = (
                        c.inner_shape.radius + c.border_radius,
                        c.inner_shape.half_height + c.border_radius,
                    );
                    (
                        unit_cylinder,
                        Vector3::new(2.0 * r, 2.0 * r, 2.0 * h),
                        Isometry3::rotation(Vector3::x() * -std::f32::consts::FRAC_PI_2),
                    )
                }
                TypedShape::Capsule(c) => {
                    let (a, b) = (vec3(c.segment.a), vec3(c.segment.b));
                    let axis = b - a;
                    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis)
                        .unwrap_or_else(UnitQuaternion::identity);
                    let mesh =
                        renderer.add_mesh(&Mesh::capsule(c.radius, 0.5 * axis.norm(), 24, 8))?;
                    let centre = Translation3::from(0.5 * (a + b));
                    (
                        mesh,
                        Vector3::repeat(1.0),
                        Isometry3::from_parts(centre, rotation),
                    )
                }
                TypedShape::ConvexPolyhedron(p) => {
                    let (vertices, indices) = p.to_trimesh();
                    let vertices: Vec<[f32; 3]> = vertices.iter().map(|v| v.to_array()).collect();
                    let mesh = renderer.add_mesh(&Mesh::from_trimesh(&vertices, &indices)?)?;
                    (mesh, Vector3::repeat(1.0), identity)
                }
                TypedShape::Compound(c) => {
                    let (vertices, indices) = compound_trimesh(c);
                    if indices.is_empty() {
                        tracing::warn!(
                            "compound collider '{}' has no piece the renderer can draw",
                            tag.name
                        );
                        continue;
                    }
                    let mesh = renderer.add_mesh(&Mesh::from_trimesh(&vertices, &indices)?)?;
                    (mesh, Vector3::repeat(1.0), identity)
                }
                TypedShape::TriMesh(t) => {
                    let vertices: Vec<[f32; 3]> =
                        t.vertices().iter().map(|v| v.to_array()).collect();
                    let mesh = renderer.add_mesh(&Mesh::from_trimesh(&vertices, t.indices())?)?;
                    (mesh, Vector3::repeat(1.0), identity)
                }
                _ => {
                    tracing::warn!(
                        "collider '{}' has a shape the renderer cannot draw",
                        tag.name
                    );
                    continue;
                }
            };
            let mut instance = Instance::new(mesh, Isometry3::identity());
            instance.scale = scale;
            instance.material = material(&tag.appearance);
            instance.class_id = tag.class.id();
            instance.instance_id = u16::try_from(index + 1).unwrap_or(u16::MAX);
            instances.push(instance);
            sources.push((tag.collider, mesh_from));
        }
        let lighting = Lighting {
            ambient,
            directional: lights
                .iter()
                .map(|l| DirectionalLight {
                    direction: -Vector3::from(l.travel_direction).cast::<f32>(),
                    color: l.color,
                    intensity: l.intensity,
                })
                .collect(),
        };
        let mut view = Self {
            sources,
            scene: RenderScene {
                instances,
                lighting,
                background: [0.55, 0.7, 0.9],
            },
        };
        view.update(world);
        Ok(view)
    }

    /// Poses every instance from its collider's current pose and returns the scene.
    pub fn update(&mut self, world: &SimWorld) -> &RenderScene {
        for (instance, (handle, mesh_from)) in self.scene.instances.iter_mut().zip(&self.sources) {
            if let Some(collider) = world.physics.colliders.get(*handle) {
                let world_from_collider: Isometry3<f32> = from_pose(collider.position()).cast();
                instance.world_from_mesh = world_from_collider * mesh_from;
            }
        }
        &self.scene
    }

    /// The scene as last updated.
    pub fn scene(&self) -> &RenderScene {
        &self.scene
    }
}

/// One triangle mesh, in the compound's frame, of every piece of a compound shape that is a
/// cuboid, convex polyhedron, cylinder or ball (other pieces are left out). Each piece is
/// convex, so every triangle is wound counter-clockwise seen from outside by orienting it
/// away from its piece's centroid (the renderer culls back faces).
pub fn compound_trimesh(compound: &Compound) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut vertices: Vec<[f32; 3]> = Vec::new();
    let mut indices: Vec<[u32; 3]> = Vec::new();
    for (pose, shape) in compound.shapes() {
        let (piece_vertices, piece_indices) = match shape.as_typed_shape() {
            TypedShape::Cuboid(c) => c.to_trimesh(),
            TypedShape::ConvexPolyhedron(p) => p.to_trimesh(),
            TypedShape::Cylinder(c) => c.to_trimesh(32),
            TypedShape::Ball(b) => b.to_trimesh(12, 24),
            _ => continue,
        };
        if piece_vertices.is_empty() {
            continue;
        }
        let world: Vec<Vector3<f32>> = piece_vertices
            .iter()
            .map(|v| vec3(pose.transform_point(*v)))
            .collect();
        let centroid = world.iter().sum::<Vector3<f32>>() / world.len() as f32;
        let base = vertices.len() as u32;
        vertices.extend(world.iter().map(|v| [v.x, v.y, v.z]));
        for [a, b, c] in piece_indices {
            let (pa, pb, pc) = (world[a as usize], world[b as usize], world[c as usize]);
            let normal = (pb - pa).cross(&(pc - pa));
            let outward = normal.dot(&((pa + pb + pc) / 3.0 - centroid)) >= 0.0;
            indices.push(if outward {
                [base + a, base + b, base + c]
            } else {
                [base + a, base + c, base + b]
            });
        }
    }
    (vertices, indices)
}

fn vec3(v: rapier3d::math::Vector) -> Vector3<f32> {
    from_vec3(v).cast()
}

/// The renderer's material for an appearance.
pub fn material(a: &Appearance) -> Material {
    Material::textured(a.texture, a.color, a.secondary_color, a.texture_scale_m)
        .with_specular(a.specular)
}

/// The pose of a camera frame (OpenCV axes: +z optical axis, +x right, +y down) in a robot
/// base frame (+x forward, +y left, +z up), mounted at `position_m` and looking forward,
/// tilted down by `tilt_down_rad`.
pub fn robot_from_camera(position_m: [f64; 3], tilt_down_rad: f64) -> Isometry3<f64> {
    let (s, c) = tilt_down_rad.sin_cos();
    let x = Vector3::new(0.0, -1.0, 0.0);
    let z = Vector3::new(c, 0.0, -s);
    let y = z.cross(&x);
    let rotation = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(Vector3::from(position_m)),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compound_pieces_become_one_outward_wound_mesh() {
        use rapier3d::math::{Pose, Vector as V};
        use rapier3d::prelude::SharedShape;
        let hull = SharedShape::convex_hull(&[
            V::new(0.0, 0.0, 0.0),
            V::new(1.0, 0.0, 0.0),
            V::new(0.0, 1.0, 0.0),
            V::new(0.0, 0.0, 1.0),
        ])
        .expect("tetrahedron");
        let compound = Compound::new(vec![
            (
                Pose::from_translation(V::new(2.0, 0.0, 0.0)),
                SharedShape::cuboid(0.5, 0.5, 0.5),
            ),
            (Pose::IDENTITY, hull),
        ]);
        let (vertices, indices) = compound_trimesh(&compound);
        assert_eq!(indices.len(), 12 + 4);
        // Divergence theorem: sum over faces of (centroid . n) area / 3 is the volume, and
        // positive only when every face is wound outwards.
        let mut volume = 0.0f32;
        for t in &indices {
            let [a, b, c] = t.map(|i| Vector3::from(vertices[i as usize]));
            volume += a.dot(&b.cross(&c)) / 6.0;
        }
        assert!((volume - (1.0 + 1.0 / 6.0)).abs() < 1e-5, "{volume}");
        let shifted = vertices[..8].iter().all(|v| v[0] >= 1.5 - 1e-6);
        assert!(shifted, "the cuboid is posed by its compound pose");
    }

    #[test]
    fn a_level_camera_looks_forward_with_y_down() {
        let pose = robot_from_camera([0.1, 0.0, 0.2], 0.0);
        let forward = pose.rotation * Vector3::z();
        let down = pose.rotation * Vector3::y();
        let right = pose.rotation * Vector3::x();
        assert!((forward - Vector3::x()).norm() < 1e-12);
        assert!((down + Vector3::z()).norm() < 1e-12);
        assert!((right + Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn tilting_down_points_the_axis_below_the_horizon() {
        let pose = robot_from_camera([0.0; 3], 30f64.to_radians());
        let forward = pose.rotation * Vector3::z();
        assert!((forward.z + 0.5).abs() < 1e-12 && forward.x > 0.8);
    }
}
