//! How a body looks and what it is: colour, procedural texture and semantic class.
//!
//! The semantic class is the ground truth that trains and scores the segmentation models;
//! the renderer writes it per pixel.

use serde::{Deserialize, Serialize};

/// What a surface is, for ground-truth labels. The discriminant is the class id in label
/// images (0 is reserved for "nothing", the sky or background).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub enum SemanticClass {
    /// Background, sky, nothing.
    Background = 0,
    /// Drivable floor.
    #[default]
    Floor = 1,
    /// A static or moving obstacle.
    Obstacle = 2,
    /// A wall.
    Wall = 3,
    /// A part of a robot.
    Robot = 4,
    /// A road surface (the quadrotor's task).
    Road = 5,
    /// Grass or soil beside a road.
    Terrain = 6,
    /// The peg-in-hole workpiece.
    Workpiece = 7,
    /// A table or work surface.
    Table = 8,
}

impl SemanticClass {
    /// The class id written into label images.
    pub fn id(self) -> u8 {
        self as u8
    }
}

/// A procedural texture, computed by the renderer from the surface position: the
/// renderer's own enum, named as it is in scenario files.
pub type TextureKind = roboloop_render::Texture;

/// How a body looks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Appearance {
    /// Base colour, linear RGB in [0, 1].
    pub color: [f32; 3],
    /// Second colour of the texture pattern, linear RGB in [0, 1].
    pub secondary_color: [f32; 3],
    /// The procedural texture.
    pub texture: TextureKind,
    /// Size of one texture period, metres (a tile, a checker square).
    pub texture_scale_m: f32,
    /// Strength of the specular highlight, 0 (matte) to 1.
    pub specular: f32,
}

impl Default for Appearance {
    fn default() -> Self {
        Self {
            color: [0.6, 0.6, 0.6],
            secondary_color: [0.3, 0.3, 0.3],
            texture: TextureKind::Plain,
            texture_scale_m: 0.5,
            specular: 0.0,
        }
    }
}
