//! A fixed sample scene for benchmarks, the CLI's bench command and the README pictures.
//!
//! A 12 x 10 m room: tiled floor, four plastered walls, a road strip with markings, patches
//! of grass and soil, a carpet, 50 boxes in wood, carbon fibre, checkerboard and plain
//! plastic, and a small robot (cylinder body, sphere head, capsule arm). `t_secs` spins
//! the boxes so consecutive benchmark frames differ. Class ids: 1 floor, 2 wall, 3 road,
//! 4 grass, 5 soil, 6 carpet, 7 box, 8 robot.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::camera::{CameraSpec, look_at};
use crate::error::RenderError;
use crate::mesh::Mesh;
use crate::renderer::Renderer;
use crate::scene::{DirectionalLight, Instance, Material, MeshId, RenderScene, Texture};

/// Number of boxes in the scene.
pub const BENCH_BOXES: usize = 50;

/// Mesh ids of the sample scene on one renderer.
#[derive(Clone, Copy, Debug)]
pub struct BenchScene {
    unit_box: MeshId,
    plane: MeshId,
    cylinder: MeshId,
    sphere: MeshId,
    capsule: MeshId,
}

impl BenchScene {
    /// Uploads the scene's meshes to `renderer`.
    pub fn upload(renderer: &mut Renderer) -> Result<Self, RenderError> {
        Ok(Self {
            unit_box: renderer.add_mesh(&Mesh::unit_box())?,
            plane: renderer.add_mesh(&Mesh::plane(0.5))?,
            cylinder: renderer.add_mesh(&Mesh::unit_cylinder(24))?,
            sphere: renderer.add_mesh(&Mesh::unit_sphere(12, 24))?,
            capsule: renderer.add_mesh(&Mesh::capsule(0.04, 0.15, 16, 4))?,
        })
    }

    /// The scene at time `t_secs` (allocates; see [`BenchScene::fill`] to reuse one).
    pub fn scene(&self, t_secs: f32) -> RenderScene {
        let mut scene = RenderScene::default();
        self.fill(t_secs, &mut scene);
        scene
    }

    /// Rebuilds `scene` in place for time `t_secs`, reusing its instance vector.
    pub fn fill(&self, t_secs: f32, scene: &mut RenderScene) {
        scene.background = [0.55, 0.7, 0.9];
        // A sun from above, behind the camera's shoulder, and a fill light from behind the
        // camera, so the walls it sees are not lit by ambient alone. Refilled in place: no
        // allocation.
        scene.lighting.ambient = [0.3, 0.3, 0.32];
        let lights = &mut scene.lighting.directional;
        lights.clear();
        lights.push(DirectionalLight {
            direction: Vector3::new(-0.3, -0.4, 1.0),
            color: [1.0, 0.97, 0.9],
            intensity: 0.75,
        });
        lights.push(DirectionalLight {
            direction: Vector3::new(-0.6, -0.5, 0.4),
            color: [0.85, 0.9, 1.0],
            intensity: 0.5,
        });
        let out = &mut scene.instances;
        out.clear();
        let mut id = 1u16;
        let mut add = |out: &mut Vec<Instance>, mesh, pose, scale: [f32; 3], material, class| {
            out.push(Instance {
                mesh,
                world_from_mesh: pose,
                scale: Vector3::from(scale),
                material,
                class_id: class,
                instance_id: id,
            });
            id += 1;
        };
        let at = |x: f32, y: f32, z: f32| Isometry3::translation(x, y, z);
        let tiles = Material::textured(
            Texture::FloorTiles,
            [0.82, 0.8, 0.76],
            [0.35, 0.35, 0.35],
            0.5,
        );
        add(
            out,
            self.plane,
            at(0.0, 0.0, 0.0),
            [12.0, 10.0, 1.0],
            tiles.with_specular(0.2),
            1,
        );
        let wall = Material::textured(Texture::Wall, [0.95, 0.91, 0.83], [0.8, 0.76, 0.68], 1.0);
        for (x, y, sx, sy) in [
            (0.0, 5.0, 12.0, 0.1),
            (0.0, -5.0, 12.0, 0.1),
            (6.0, 0.0, 0.1, 10.0),
            (-6.0, 0.0, 0.1, 10.0),
        ] {
            add(out, self.unit_box, at(x, y, 1.25), [sx, sy, 2.5], wall, 2);
        }
        let road = Material::textured(
            Texture::RoadMarkings,
            [0.2, 0.2, 0.21],
            [0.95, 0.95, 0.9],
            0.8,
        );
        add(
            out,
            self.plane,
            at(0.0, -3.2, 0.002),
            [11.0, 2.0, 1.0],
            road,
            3,
        );
        let grass = Material::textured(Texture::Grass, [0.18, 0.42, 0.12], [0.35, 0.55, 0.18], 1.0);
        add(
            out,
            self.plane,
            at(-4.0, 2.5, 0.002),
            [3.5, 4.0, 1.0],
            grass,
            4,
        );
        let soil = Material::textured(Texture::Soil, [0.36, 0.25, 0.16], [0.5, 0.38, 0.26], 0.6);
        add(
            out,
            self.plane,
            at(4.2, 2.8, 0.002),
            [3.0, 3.5, 1.0],
            soil,
            5,
        );
        let carpet = Material::textured(Texture::Carpet, [0.5, 0.12, 0.12], [0.35, 0.08, 0.1], 0.5);
        add(
            out,
            self.plane,
            at(0.5, 3.0, 0.002),
            [2.5, 2.0, 1.0],
            carpet,
            6,
        );
        let box_materials = [
            Material::textured(Texture::Wood, [0.72, 0.52, 0.3], [0.5, 0.33, 0.17], 0.05),
            Material::textured(
                Texture::CarbonFibre,
                [0.05, 0.05, 0.06],
                [0.3, 0.3, 0.33],
                0.01,
            )
            .with_specular(0.6),
            Material::textured(Texture::Checkerboard, [0.9, 0.9, 0.9], [0.1, 0.1, 0.1], 0.1),
            Material::plain([0.85, 0.3, 0.2]).with_specular(0.4),
            Material::plain([0.2, 0.45, 0.85]).with_specular(0.4),
        ];
        for k in 0..BENCH_BOXES {
            let (i, j) = ((k % 10) as f32, (k / 10) as f32);
            let size = 0.2 + 0.1 * ((k * 7) % 4) as f32;
            let yaw = 0.3 * k as f32 + 0.5 * t_secs;
            let pose = Isometry3::from_parts(
                Translation3::new(-4.5 + i, -1.5 + 0.9 * j, 0.5 * size),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            );
            let material = box_materials[k % box_materials.len()];
            add(
                out,
                self.unit_box,
                pose,
                [size, size * 0.8, size],
                material,
                7,
            );
        }
        let body = Material::plain([0.9, 0.75, 0.1]).with_specular(0.5);
        add(
            out,
            self.cylinder,
            at(2.0, -0.8, 0.2),
            [0.4, 0.4, 0.4],
            body,
            8,
        );
        let head = Material::plain([0.15, 0.15, 0.15]).with_specular(0.8);
        add(
            out,
            self.sphere,
            at(2.0, -0.8, 0.5),
            [0.25, 0.25, 0.25],
            head,
            8,
        );
        let arm = Isometry3::from_parts(
            Translation3::new(2.25, -0.8, 0.45),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.6),
        );
        add(
            out,
            self.capsule,
            arm,
            [1.0, 1.0, 1.0],
            Material::plain([0.7, 0.7, 0.72]),
            8,
        );
    }

    /// A camera in one corner of the room looking across the boxes, `width x height`,
    /// 80 degree horizontal field of view.
    pub fn camera(&self, width: u32, height: u32) -> Result<CameraSpec, RenderError> {
        let pose = look_at(
            &Point3::new(-5.0, -4.6, 2.4),
            &Point3::new(0.5, 0.5, 0.0),
            &Vector3::z(),
        )?;
        Ok(CameraSpec {
            width,
            height,
            fov_x_rad: 80f32.to_radians(),
            near_m: 0.05,
            far_m: 40.0,
            world_from_camera: pose,
        })
    }
}
