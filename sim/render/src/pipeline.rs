//! GPU-side layouts of the scene shader and its pipelines, one per [`Texture`] and number
//! of directional lights.
//!
//! The texture is a pipeline-overridable constant (`TEXTURE_KIND` in `scene.wgsl`) rather
//! than a per-fragment switch: llvmpipe evaluates every arm of a divergent-looking branch,
//! which made a switch over eleven textures cost every one of them (measured: 5.2 ms vs
//! about 1.9 ms per 160x120 frame). The light count is one too (`LIGHT_COUNT`), so the
//! lighting loop has a constant trip count: 0.67 instead of 0.88 ms per 160x120 frame of
//! the sample scene. Pipelines are built the first time a (texture, light count) is drawn.

use std::borrow::Cow;

use bytemuck::{Pod, Zeroable};

use crate::scene::{MAX_LIGHTS, Texture};
use crate::targets::{COLOR_FORMAT, DEPTH_FORMAT, UINT_FORMAT};

/// WGSL source of the scene shader.
pub const SCENE_WGSL: &str = include_str!("shaders/scene.wgsl");

/// Per-vertex data: position and normal in the mesh frame.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
}

/// Per-instance data, laid out as `VertexIn` locations 2-10 in `scene.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct InstanceRaw {
    /// Rows of camera_from_mesh * diag(scale).
    pub m: [[f32; 4]; 3],
    /// Rows of the normal matrix; w = scale component.
    pub n: [[f32; 4]; 3],
    /// Albedo, specular.
    pub color: [f32; 4],
    /// Secondary colour, texture scale in metres.
    pub secondary: [f32; 4],
    /// class_id | instance_id << 8.
    pub label: u32,
}

/// The uniform block `Globals` in `scene.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct Globals {
    /// Column-major, as WGSL's `mat4x4<f32>`.
    pub clip_from_camera: [[f32; 4]; 4],
    pub ambient: [f32; 4],
    pub light_count: [u32; 4],
    /// Per light: camera-frame direction (xyz, 0), colour * intensity (rgb, 0).
    pub lights: [[f32; 8]; MAX_LIGHTS],
}

/// The shader module, its layouts, and the pipelines built so far.
pub(crate) struct Pipelines {
    shader: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    pub globals_layout: wgpu::BindGroupLayout,
    /// Indexed by texture code, then light count.
    built: [[Option<wgpu::RenderPipeline>; MAX_LIGHTS + 1]; Texture::ALL.len()],
}

impl Pipelines {
    /// Compiles the shader and builds the [`Texture::Plain`] pipeline with one light (so
    /// shader errors show at start-up).
    pub fn new(device: &wgpu::Device) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(SCENE_WGSL)),
        });
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&globals_layout)],
            immediate_size: 0,
        });
        let mut pipelines = Self {
            shader,
            layout,
            globals_layout,
            built: Default::default(),
        };
        pipelines.ensure(device, Texture::Plain, 1);
        pipelines
    }

    /// Builds the pipeline for `texture` lit by `lights` directional lights if it does not
    /// exist yet. `lights` above [`MAX_LIGHTS`] is clamped (the caller rejects such
    /// scenes first).
    pub fn ensure(&mut self, device: &wgpu::Device, texture: Texture, lights: usize) {
        let lights = lights.min(MAX_LIGHTS);
        let slot = &mut self.built[texture.shader_code() as usize][lights];
        if slot.is_none() {
            *slot = Some(create(device, &self.shader, &self.layout, texture, lights));
        }
    }

    /// The pipeline for `texture` and `lights`, if [`Pipelines::ensure`] built it.
    pub fn get(&self, texture: Texture, lights: usize) -> Option<&wgpu::RenderPipeline> {
        self.built[texture.shader_code() as usize]
            .get(lights)?
            .as_ref()
    }
}

fn create(
    device: &wgpu::Device,
    shader: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    texture: Texture,
    lights: usize,
) -> wgpu::RenderPipeline {
    let vertex_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
    let instance_attributes = wgpu::vertex_attr_array![
        2 => Float32x4, 3 => Float32x4, 4 => Float32x4,
        5 => Float32x4, 6 => Float32x4, 7 => Float32x4,
        8 => Float32x4, 9 => Float32x4, 10 => Uint32
    ];
    let buffers = [
        Some(wgpu::VertexBufferLayout {
            array_stride: size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &vertex_attributes,
        }),
        Some(wgpu::VertexBufferLayout {
            array_stride: size_of::<InstanceRaw>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &instance_attributes,
        }),
    ];
    let target = |format| {
        Some(wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })
    };
    let constants = [
        ("TEXTURE_KIND", f64::from(texture.shader_code())),
        ("LIGHT_COUNT", lights as f64),
    ];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("scene"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            // Meshes wind counter-clockwise seen from outside. Culling back faces halves
            // the fragments of closed shapes, whose hidden faces would otherwise be shaded
            // whenever they are drawn before the visible ones.
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: Some(wgpu::Face::Back),
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            // Reverse depth: nearer is larger.
            depth_compare: Some(wgpu::CompareFunction::Greater),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some("fs_main"),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            },
            targets: &[
                target(COLOR_FORMAT),
                target(UINT_FORMAT),
                target(UINT_FORMAT),
            ],
        }),
        multiview_mask: None,
        cache: None,
    })
}
