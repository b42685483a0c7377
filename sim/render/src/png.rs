//! PNG files of a [`Frame`] for reports and debugging: colour, a label colour map, and a
//! depth ramp.
//!
//! These allocate and are meant for occasional snapshots, not for every frame of a run.

use std::path::Path;

use crate::error::RenderError;
use crate::frame::Frame;

/// Colours of class ids 1..=16; id 0 (background) is black, ids above 16 get a hashed colour.
const PALETTE: [[u8; 3]; 16] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [188, 189, 34],
    [23, 190, 207],
    [174, 199, 232],
    [255, 187, 120],
    [152, 223, 138],
    [255, 152, 150],
    [197, 176, 213],
    [219, 219, 141],
    [158, 218, 229],
];

/// The fixed display colour of a class id (black for 0).
pub fn label_color(class_id: u8) -> [u8; 3] {
    match class_id {
        0 => [0, 0, 0],
        1..=16 => PALETTE[usize::from(class_id) - 1],
        _ => {
            let h = u32::from(class_id)
                .wrapping_mul(0x9e37_79b9)
                .rotate_left(13);
            let [a, b, c, _] = h.to_le_bytes();
            [a | 0x40, b | 0x40, c | 0x40]
        }
    }
}

/// Writes the colour image as an 8-bit RGBA PNG.
pub fn write_color(path: impl AsRef<Path>, frame: &Frame) -> Result<(), RenderError> {
    frame.check_size()?;
    save(
        path.as_ref(),
        &frame.color_rgba,
        frame,
        image::ExtendedColorType::Rgba8,
    )
}

/// Writes the class ids as an RGB PNG through [`label_color`].
pub fn write_labels(path: impl AsRef<Path>, frame: &Frame) -> Result<(), RenderError> {
    frame.check_size()?;
    let rgb: Vec<u8> = frame
        .class_id
        .iter()
        .flat_map(|&c| label_color(c))
        .collect();
    save(path.as_ref(), &rgb, frame, image::ExtendedColorType::Rgb8)
}

/// Writes the depth as an 8-bit grey PNG: the nearest finite depth in the frame is white,
/// the farthest black, linear in between; background (infinite depth) is black.
pub fn write_depth(path: impl AsRef<Path>, frame: &Frame) -> Result<(), RenderError> {
    frame.check_size()?;
    let finite = frame.depth_m.iter().copied().filter(|d| d.is_finite());
    let (near, far) = finite.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), d| {
        (lo.min(d), hi.max(d))
    });
    let span = (far - near).max(1e-6);
    let grey: Vec<u8> = frame
        .depth_m
        .iter()
        .map(|&d| {
            if d.is_finite() {
                (255.0 * (far - d) / span).round().clamp(0.0, 255.0) as u8
            } else {
                0
            }
        })
        .collect();
    save(path.as_ref(), &grey, frame, image::ExtendedColorType::L8)
}

fn save(
    path: &Path,
    bytes: &[u8],
    frame: &Frame,
    color: image::ExtendedColorType,
) -> Result<(), RenderError> {
    image::save_buffer_with_format(
        path,
        bytes,
        frame.width,
        frame.height,
        color,
        image::ImageFormat::Png,
    )
    .map_err(|source| RenderError::Png {
        path: path.to_owned(),
        source,
    })
}
