//! What to draw: instances of uploaded meshes, their materials, and the lighting.
//!
//! A [`RenderScene`] is plain data rebuilt (or edited in place) by the caller each frame; the
//! renderer reads it and keeps nothing. Poses are in the world frame (Z up, metres, radians).
//! Procedural textures ([`Texture`]) are evaluated in the shader from the mesh-local position
//! scaled to metres (`scale .* p_mesh`), so a texture moves with its object and keeps its
//! size in metres whatever the scale; each face uses the two mesh axes across it (the
//! dominant axis of its mesh-local normal is dropped). Noise is an integer hash: no image
//! files, and the same bytes on every run.

use nalgebra::{Isometry3, Vector3};

/// The most directional lights one scene may hold.
pub const MAX_LIGHTS: usize = 4;

/// Handle of a mesh uploaded with [`crate::Renderer::add_mesh`]; valid for that renderer only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MeshId(pub(crate) u32);

impl MeshId {
    /// The id as an index (0 for the first mesh added).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// Everything one frame draws.
#[derive(Clone, Debug, Default)]
pub struct RenderScene {
    /// Objects to draw, in any order.
    pub instances: Vec<Instance>,
    /// Ambient and directional lights.
    pub lighting: Lighting,
    /// Linear RGB in 0..1 of pixels that no instance covers (class id 0, depth infinite).
    pub background: [f32; 3],
}

/// One placed, scaled, coloured copy of a mesh.
#[derive(Clone, Debug)]
pub struct Instance {
    /// Which uploaded mesh.
    pub mesh: MeshId,
    /// Pose of the mesh frame in the world.
    pub world_from_mesh: Isometry3<f32>,
    /// Per-axis scale applied in the mesh frame before the pose; for `unit_*` meshes the full
    /// size in metres. Components must be finite; zero flattens the mesh.
    pub scale: Vector3<f32>,
    /// Surface appearance.
    pub material: Material,
    /// Semantic class written to [`crate::Frame::class_id`]; 0 means background, so give
    /// objects 1..=255.
    pub class_id: u8,
    /// Object id written to [`crate::Frame::instance_id`]; 0 means background.
    pub instance_id: u16,
}

impl Instance {
    /// An instance of `mesh` at `world_from_mesh` with unit scale, a plain grey material and
    /// class / instance id 1.
    pub fn new(mesh: MeshId, world_from_mesh: Isometry3<f32>) -> Self {
        Self {
            mesh,
            world_from_mesh,
            scale: Vector3::new(1.0, 1.0, 1.0),
            material: Material::default(),
            class_id: 1,
            instance_id: 1,
        }
    }
}

/// Surface appearance: a base colour, an optional procedural pattern and a highlight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Base linear RGB albedo in 0..1.
    pub color: [f32; 3],
    /// Procedural pattern mixed from `color` and `secondary_color`.
    pub texture: Texture,
    /// Second colour of the pattern (tile grout, road paint, dark checker squares, ...).
    pub secondary_color: [f32; 3],
    /// Size of one pattern period in metres: checker square, tile, weave cell (typically
    /// 0.05-1.0). For [`Texture::RoadMarkings`] the lane width. Must be > 0.
    pub texture_scale_m: f32,
    /// Blinn-Phong highlight strength, 0 (matte) to 1 (glossy plastic); typical 0-0.5.
    pub specular: f32,
}

impl Default for Material {
    fn default() -> Self {
        Self::plain([0.6, 0.6, 0.6])
    }
}

impl Material {
    /// A matte, untextured material of `color`.
    pub fn plain(color: [f32; 3]) -> Self {
        Self {
            color,
            texture: Texture::Plain,
            secondary_color: color,
            texture_scale_m: 1.0,
            specular: 0.0,
        }
    }

    /// A matte `texture` of `color` and `secondary_color` with period `texture_scale_m`.
    pub fn textured(
        texture: Texture,
        color: [f32; 3],
        secondary_color: [f32; 3],
        texture_scale_m: f32,
    ) -> Self {
        Self {
            color,
            texture,
            secondary_color,
            texture_scale_m,
            specular: 0.0,
        }
    }

    /// The same material with `specular` set.
    pub fn with_specular(mut self, specular: f32) -> Self {
        self.specular = specular;
        self
    }
}

/// Procedural surface patterns, computed in the fragment shader.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum Texture {
    /// Uniform `color`.
    #[default]
    Plain,
    /// Squares of side `texture_scale_m` alternating `color` / `secondary_color`.
    Checkerboard,
    /// Square tiles of side `texture_scale_m` in `color` with slight per-tile variation,
    /// separated by thin grout lines of `secondary_color`.
    FloorTiles,
    /// Fine fibrous noise mixing `color` and `secondary_color`.
    Carpet,
    /// Painted plaster: `color` with faint low-frequency blotches of `secondary_color`.
    Wall,
    /// Dark grey (`color`) with fine speckle noise.
    Asphalt,
    /// Asphalt in `color` with paint in `secondary_color`: a dashed centre line on mesh-local
    /// y = 0 running along mesh-local X, and solid edge lines at y = +-`texture_scale_m`
    /// (the lane width). Lines are `0.06 * texture_scale_m` wide; dashes and gaps
    /// are `texture_scale_m` long.
    RoadMarkings,
    /// Blades of grass: noise between `color` and `secondary_color`.
    Grass,
    /// Mottled soil: multi-octave noise between `color` and `secondary_color`.
    Soil,
    /// Dark 2x2 twill weave with `texture_scale_m` per tow; pair it with a specular of
    /// about 0.6 for its sheen.
    CarbonFibre,
    /// Wood grain: rings around the mesh-local X axis, `texture_scale_m` apart, between
    /// `color` (early wood) and `secondary_color` (late wood); stripes along X on the sides.
    Wood,
}

impl Texture {
    /// Every texture, in [`Texture::shader_code`] order.
    pub const ALL: [Texture; 11] = [
        Self::Plain,
        Self::Checkerboard,
        Self::FloorTiles,
        Self::Carpet,
        Self::Wall,
        Self::Asphalt,
        Self::RoadMarkings,
        Self::Grass,
        Self::Soil,
        Self::CarbonFibre,
        Self::Wood,
    ];

    /// Draw-order rank: textures usually found on objects first, then ground covers, then
    /// floors and walls. Drawing probable occluders first lets the depth test reject hidden
    /// fragments before shading them (llvmpipe shades every fragment that passes).
    pub(crate) fn draw_rank(self) -> u32 {
        match self {
            Self::Plain => 0,
            Self::Checkerboard => 1,
            Self::CarbonFibre => 2,
            Self::Wood => 3,
            Self::RoadMarkings => 4,
            Self::Asphalt => 5,
            Self::Grass => 6,
            Self::Soil => 7,
            Self::Carpet => 8,
            Self::FloorTiles => 9,
            Self::Wall => 10,
        }
    }

    /// The value of the shader's `TEXTURE_KIND` pipeline constant (`TEX_*` in `scene.wgsl`),
    /// also the index in [`Texture::ALL`].
    pub fn shader_code(self) -> u32 {
        match self {
            Self::Plain => 0,
            Self::Checkerboard => 1,
            Self::FloorTiles => 2,
            Self::Carpet => 3,
            Self::Wall => 4,
            Self::Asphalt => 5,
            Self::RoadMarkings => 6,
            Self::Grass => 7,
            Self::Soil => 8,
            Self::CarbonFibre => 9,
            Self::Wood => 10,
        }
    }
}

/// Ambient plus directional lights; shading is Lambert + ambient + Blinn-Phong highlight.
#[derive(Clone, Debug, PartialEq)]
pub struct Lighting {
    /// Ambient linear RGB added to every surface (times its albedo); typical 0.2-0.4.
    pub ambient: [f32; 3],
    /// Up to [`MAX_LIGHTS`] sun-like lights.
    pub directional: Vec<DirectionalLight>,
}

impl Default for Lighting {
    /// A soft ambient term and one sun from above and slightly to the side.
    fn default() -> Self {
        Self {
            ambient: [0.3, 0.3, 0.3],
            directional: vec![DirectionalLight {
                direction: Vector3::new(0.3, 0.2, 1.0),
                color: [1.0, 1.0, 1.0],
                intensity: 0.8,
            }],
        }
    }
}

/// A light infinitely far away.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionalLight {
    /// World-frame direction from a surface *towards* the light (need not be unit length,
    /// must not be zero). A sun overhead is (0, 0, 1).
    pub direction: Vector3<f32>,
    /// Linear RGB colour in 0..1.
    pub color: [f32; 3],
    /// Multiplier on `color`; typical 0.5-1.
    pub intensity: f32,
}
