//! The renderer: owns the device, pipelines (one per texture in use), meshes and reusable
//! buffers; renders one view per call into a caller-owned [`Frame`].
//!
//! Inputs: a [`RenderScene`] (world frame) and a [`CameraSpec`]. Output: the frame's colour,
//! class id, instance id and metric depth, all from one render pass, so labels match colour
//! pixel for pixel. Per call: one buffer write (globals and instances together: wgpu's GL
//! backend creates, maps and deletes a staging buffer per write), one submit, one map of
//! one staging buffer. Nothing is allocated on our side in steady state (the scratch
//! vectors and targets are reused; wgpu's GL backend itself makes ~130 small allocations
//! per frame, independent of the instance count: `tests/steady_state_allocations.rs`).

use std::sync::Arc;
use std::sync::atomic::AtomicU8;

use nalgebra::{Isometry3, Matrix3, Point3};

use crate::camera::CameraSpec;
use crate::cull::{Bounds, Frustum};
use crate::device::{AdapterSummary, BackendChoice, Gpu};
use crate::error::RenderError;
use crate::frame::Frame;
use crate::mesh::Mesh;
use crate::pipeline::{Globals, InstanceRaw, Pipelines, Vertex};
use crate::scene::{Instance, Lighting, MAX_LIGHTS, MeshId, RenderScene};
use crate::targets::TargetCache;

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    bounds: Bounds,
}

/// One instance's place in the draw order: (texture draw rank, mesh, camera-z bits of its
/// origin, index in the scene). Sorting groups draws by pipeline and mesh, near to far.
type DrawKey = (u32, u32, u32, u32);

/// Offscreen renderer for colour, labels and depth. See the module docs.
pub struct Renderer {
    gpu: Gpu,
    pipelines: Pipelines,
    /// This frame's data in one buffer, uploaded with one write: the globals uniform
    /// block at offset 0, the instances from [`INSTANCES_OFFSET`].
    frame_data: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    meshes: Vec<GpuMesh>,
    instance_capacity: usize,
    /// The bytes of the next upload (globals, padding, instances).
    upload: Vec<u8>,
    targets: TargetCache,
    map_state: Arc<AtomicU8>,
    /// Draw order of this frame's instances.
    order: Vec<DrawKey>,
    raw: Vec<InstanceRaw>,
    /// Whether instances outside the view frustum are skipped (the default).
    culling: bool,
}

impl Renderer {
    /// Opens a device on `backend` and builds the pipeline. Fails with
    /// [`RenderError::NoAdapter`], naming what to install, when no adapter exists.
    pub fn new(backend: BackendChoice) -> Result<Self, RenderError> {
        let gpu = Gpu::open(backend)?;
        let device = &gpu.device;
        let pipelines = Pipelines::new(device);
        let instance_capacity = 64;
        let (frame_data, bind_group) = create_frame_data(device, &pipelines, instance_capacity);
        gpu.take_error()?;
        Ok(Self {
            gpu,
            pipelines,
            frame_data,
            bind_group,
            meshes: Vec::new(),
            instance_capacity,
            upload: Vec::new(),
            targets: TargetCache::default(),
            map_state: Arc::new(AtomicU8::new(0)),
            order: Vec::new(),
            raw: Vec::new(),
            culling: true,
        })
    }

    /// Turns view-frustum culling on (the default) or off. Culling skips only instances
    /// whose bounding sphere is entirely outside the view, so frames are the same bit for
    /// bit either way; turning it off is for checking exactly that.
    pub fn set_frustum_culling(&mut self, enabled: bool) {
        self.culling = enabled;
    }

    /// How many instances the last frame drew (those left after culling).
    pub fn drawn_instances(&self) -> usize {
        self.order.len()
    }

    /// Adapter name, backend and device type.
    pub fn adapter_info(&self) -> AdapterSummary {
        self.gpu.summary.clone()
    }

    /// Uploads `mesh` once; instances refer to it by the returned id.
    pub fn add_mesh(&mut self, mesh: &Mesh) -> Result<MeshId, RenderError> {
        mesh.validate()?;
        let vertices: Vec<Vertex> = mesh
            .positions
            .iter()
            .zip(&mesh.normals)
            .map(|(&position, &normal)| Vertex { position, normal })
            .collect();
        let buffer = |label: &str, bytes: &[u8], usage| {
            let buffer = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                // Empty meshes still get a valid (never drawn) buffer.
                size: (bytes.len() as u64).max(16).next_multiple_of(4),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.gpu.queue.write_buffer(&buffer, 0, bytes);
            buffer
        };
        let gpu_mesh = GpuMesh {
            vertices: buffer(
                "mesh vertices",
                bytemuck::cast_slice(&vertices),
                wgpu::BufferUsages::VERTEX,
            ),
            indices: buffer(
                "mesh indices",
                bytemuck::cast_slice(&mesh.indices),
                wgpu::BufferUsages::INDEX,
            ),
            index_count: mesh.indices.len() as u32,
            bounds: Bounds::of(mesh),
        };
        self.gpu.take_error()?;
        let id = MeshId(self.meshes.len() as u32);
        self.meshes.push(gpu_mesh);
        Ok(id)
    }

    /// Renders `scene` seen by `camera` into `frame`, resizing it if needed (its buffers
    /// keep their capacity, so a steady loop does not allocate).
    pub fn render(
        &mut self,
        scene: &RenderScene,
        camera: &CameraSpec,
        frame: &mut Frame,
    ) -> Result<(), RenderError> {
        camera.validate(self.gpu.limits.max_texture_dimension_2d)?;
        let camera_from_world = camera.world_from_camera.inverse();
        let intrinsics = camera.intrinsics();
        let globals = globals_for(camera, &camera_from_world, &scene.lighting)?;
        self.prepare_instances(scene, camera, &camera_from_world)?;

        let queue = &self.gpu.queue;
        // One write, so one staging buffer per frame (wgpu's GL backend creates, maps and
        // deletes one per write).
        self.upload.clear();
        self.upload.extend_from_slice(bytemuck::bytes_of(&globals));
        self.upload.resize(INSTANCES_OFFSET as usize, 0);
        self.upload
            .extend_from_slice(bytemuck::cast_slice(&self.raw));
        queue.write_buffer(&self.frame_data, 0, &self.upload);
        let device = &self.gpu.device;
        let targets = self.targets.get(device, camera.width, camera.height);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("render view"),
        });
        {
            let [r, g, b] = scene.background.map(|c| f64::from(c.clamp(0.0, 1.0)));
            let attachment = |view, clear| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(clear),
                        store: wgpu::StoreOp::Store,
                    },
                })
            };
            // Integer targets take whole-number clear values: label 0, depth bits +inf.
            let uint = |v: u32| wgpu::Color {
                r: f64::from(v),
                g: 0.0,
                b: 0.0,
                a: 0.0,
            };
            let color_attachments = [
                attachment(&targets.color_view, wgpu::Color { r, g, b, a: 1.0 }),
                attachment(&targets.label_view, uint(0)),
                attachment(&targets.depth_bits_view, uint(f32::INFINITY.to_bits())),
            ];
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &color_attachments,
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &targets.depth_view,
                    // Reverse depth: far = 0.
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let lights = scene.lighting.directional.len();
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(1, self.frame_data.slice(INSTANCES_OFFSET..));
            let mut start = 0;
            while start < self.order.len() {
                let (rank, mesh_index, _, first) = self.order[start];
                let end = start
                    + self.order[start..]
                        .iter()
                        .take_while(|k| k.0 == rank && k.1 == mesh_index)
                        .count();
                let texture = scene.instances[first as usize].material.texture;
                let mesh = &self.meshes[mesh_index as usize];
                if let Some(pipeline) = self.pipelines.get(texture, lights)
                    && mesh.index_count > 0
                {
                    pass.set_pipeline(pipeline);
                    pass.set_vertex_buffer(0, mesh.vertices.slice(..));
                    pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..mesh.index_count, 0, start as u32..end as u32);
                }
                start = end;
            }
        }
        targets.encode_copies(&mut encoder);
        queue.submit(std::iter::once(encoder.finish()));
        frame.resize(camera.width, camera.height);
        frame.intrinsics = intrinsics;
        frame.world_from_camera = camera.world_from_camera;
        targets.read_into(device, &self.map_state, frame)?;
        self.gpu.take_error()
    }

    /// Checks every instance, drops those outside the view frustum (see [`crate::cull`]),
    /// sorts the rest into draw order (see [`DrawKey`]), fills `self.raw` in that order,
    /// builds missing pipelines, and grows the instance buffer when the scene outgrows it.
    fn prepare_instances(
        &mut self,
        scene: &RenderScene,
        camera: &CameraSpec,
        camera_from_world: &Isometry3<f64>,
    ) -> Result<(), RenderError> {
        self.order.clear();
        let lights = scene.lighting.directional.len();
        let frustum = Frustum::of(camera);
        for (i, instance) in scene.instances.iter().enumerate() {
            if instance.mesh.index() >= self.meshes.len() {
                return Err(RenderError::UnknownMesh {
                    instance: i,
                    mesh: instance.mesh,
                });
            }
            let bounds = &self.meshes[instance.mesh.index()].bounds;
            if self.culling && frustum.excludes(instance, bounds, camera_from_world) {
                // Not drawn, but checked like any other, so a bad instance fails the
                // frame wherever it is.
                instance_raw(instance, i, camera_from_world)?;
                continue;
            }
            let origin = Point3::from(instance.world_from_mesh.translation.vector.cast::<f64>());
            // Non-negative f32 bits sort like the numbers; NaN is caught in instance_raw.
            let z = (camera_from_world * origin).z.max(0.0) as f32;
            let texture = instance.material.texture;
            self.order
                .push((texture.draw_rank(), instance.mesh.0, z.to_bits(), i as u32));
            self.pipelines.ensure(&self.gpu.device, texture, lights);
        }
        self.order.sort_unstable();
        self.raw.clear();
        for &(_, _, _, i) in &self.order {
            let raw = instance_raw(&scene.instances[i as usize], i as usize, camera_from_world)?;
            self.raw.push(raw);
        }
        if self.raw.len() > self.instance_capacity {
            self.instance_capacity = self.raw.len().next_power_of_two();
            (self.frame_data, self.bind_group) =
                create_frame_data(&self.gpu.device, &self.pipelines, self.instance_capacity);
        }
        Ok(())
    }
}

/// Camera-frame instance data for one instance; checks it for bad numbers.
fn instance_raw(
    instance: &Instance,
    index: usize,
    camera_from_world: &Isometry3<f64>,
) -> Result<InstanceRaw, RenderError> {
    let material = &instance.material;
    let s = instance.scale;
    let pose = instance.world_from_mesh.to_homogeneous();
    let colours = material.color.iter().chain(&material.secondary_color);
    let finite = pose
        .iter()
        .chain(s.iter())
        .chain(colours)
        .all(|c| c.is_finite())
        && material.specular.is_finite();
    if !finite {
        return Err(RenderError::NonFinite(format!(
            "instance {index} (class {}, id {}): pose, scale or material",
            instance.class_id, instance.instance_id
        )));
    }
    if !(material.texture_scale_m > 0.0 && material.texture_scale_m.is_finite()) {
        return Err(RenderError::InvalidScene(format!(
            "instance {index}: texture_scale_m {} must be > 0",
            material.texture_scale_m
        )));
    }
    let camera_from_mesh = camera_from_world * instance.world_from_mesh.cast::<f64>();
    let r = camera_from_mesh.rotation.to_rotation_matrix().into_inner();
    let t = camera_from_mesh.translation.vector;
    let scale = s.cast::<f64>();
    let a = r * Matrix3::from_diagonal(&scale);
    // Normals transform by the inverse transpose of diag(s), i.e. (up to a factor) its
    // cofactor, which stays finite when one scale is zero.
    let cof = nalgebra::Vector3::new(scale.y * scale.z, scale.x * scale.z, scale.x * scale.y);
    let nm = if cof.iter().any(|&c| c != 0.0) {
        r * Matrix3::from_diagonal(&cof)
    } else {
        r
    };
    let row =
        |m: &Matrix3<f64>, i: usize, w: f64| [m[(i, 0)], m[(i, 1)], m[(i, 2)], w].map(|v| v as f32);
    let [c0, c1, c2] = material.color;
    let [d0, d1, d2] = material.secondary_color;
    let label = u32::from(instance.class_id) | (u32::from(instance.instance_id) << 8);
    Ok(InstanceRaw {
        m: [row(&a, 0, t.x), row(&a, 1, t.y), row(&a, 2, t.z)],
        n: [
            row(&nm, 0, scale.x),
            row(&nm, 1, scale.y),
            row(&nm, 2, scale.z),
        ],
        color: [c0, c1, c2, material.specular.max(0.0)],
        secondary: [d0, d1, d2, material.texture_scale_m],
        label,
    })
}

/// The uniform block: projection from K and lights rotated into the camera frame.
fn globals_for(
    camera: &CameraSpec,
    camera_from_world: &Isometry3<f64>,
    lighting: &Lighting,
) -> Result<Globals, RenderError> {
    if lighting.directional.len() > MAX_LIGHTS {
        return Err(RenderError::TooManyLights {
            count: lighting.directional.len(),
            max: MAX_LIGHTS,
        });
    }
    let clip = camera
        .intrinsics()
        .clip_from_camera(f64::from(camera.near_m), f64::from(camera.far_m));
    let mut clip_from_camera = [[0.0f32; 4]; 4];
    for (c, col) in clip_from_camera.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = clip[(r, c)] as f32;
        }
    }
    let [a0, a1, a2] = lighting.ambient;
    let mut globals = Globals {
        clip_from_camera,
        ambient: [a0, a1, a2, 0.0],
        light_count: [lighting.directional.len() as u32, 0, 0, 0],
        lights: [[0.0; 8]; MAX_LIGHTS],
    };
    for (k, light) in lighting.directional.iter().enumerate() {
        let d = light.direction.cast::<f64>();
        let colour = light.color.iter().chain([&light.intensity]);
        if !(d.iter().all(|c| c.is_finite()) && colour.into_iter().all(|c| c.is_finite())) {
            return Err(RenderError::NonFinite(format!("directional light {k}")));
        }
        let norm = d.norm();
        if norm == 0.0 {
            return Err(RenderError::InvalidScene(format!(
                "directional light {k} has a zero direction"
            )));
        }
        let dir = camera_from_world.rotation * (d / norm);
        let [r, g, b] = light.color.map(|c| c * light.intensity);
        globals.lights[k] = [dir.x as f32, dir.y as f32, dir.z as f32, 0.0, r, g, b, 0.0];
    }
    if !lighting.ambient.iter().all(|c| c.is_finite()) {
        return Err(RenderError::NonFinite("ambient light".into()));
    }
    Ok(globals)
}

/// Where the instances start in the frame-data buffer: past the globals, at a multiple of
/// 256 bytes (wgpu's largest uniform and vertex offset alignment).
const INSTANCES_OFFSET: u64 = size_of::<Globals>().next_multiple_of(256) as u64;

/// The frame-data buffer for `capacity` instances and the bind group of its globals.
fn create_frame_data(
    device: &wgpu::Device,
    pipelines: &Pipelines,
    capacity: usize,
) -> (wgpu::Buffer, wgpu::BindGroup) {
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("frame data"),
        size: INSTANCES_OFFSET + (capacity * size_of::<InstanceRaw>()) as u64,
        usage: wgpu::BufferUsages::UNIFORM
            | wgpu::BufferUsages::VERTEX
            | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("globals"),
        layout: &pipelines.globals_layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &buffer,
                offset: 0,
                size: wgpu::BufferSize::new(size_of::<Globals>() as u64),
            }),
        }],
    });
    (buffer, bind_group)
}
