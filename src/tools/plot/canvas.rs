//! What every figure shares: the embedded font, the palette, writing one drawing as both
//! PNG and SVG, and a chart frame with equal metres on both axes.
//!
//! A figure is drawn once per backend through [`Figure::draw`]: into an SVG string and into
//! an RGB buffer that the workspace's `image` crate encodes as PNG (plotters' own encoder
//! would bring a second, older `image`). Both files are written atomically.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::error::Error;
use crate::outputs::report::write_atomic;
use crate::tools::plot::raster::Raster;

/// DejaVu Sans (assets/fonts/, with its licence): text needs no system font library.
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// What drawing on a backend returns.
pub type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A chart with metres on both axes.
pub type MapChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One figure, drawable on any plotters backend.
pub trait Figure {
    /// Width and height, pixels.
    fn size(&self) -> (u32, u32);
    /// Draws the whole figure on `root` (already filled white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Trajectory, and the robot's own path in every map.
pub const TRAJECTORY: RGBColor = RGBColor(214, 39, 40);
/// The planned (global) path.
pub const PLANNED: RGBColor = RGBColor(44, 160, 44);
/// Earlier plans, a reference line (centre line, waypoints).
pub const REFERENCE: RGBColor = RGBColor(31, 119, 180);
/// Secondary series (odometry, bounds).
pub const SECONDARY: RGBColor = RGBColor(120, 120, 120);
/// Grid lines at the labelled ticks.
pub const GRID: RGBColor = RGBColor(218, 218, 218);
/// Grid lines between them.
pub const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);

/// A text style of the embedded font, `size_px` high.
pub fn text(size_px: u32) -> TextStyle<'static> {
    ("sans-serif", size_px).into_font().color(&BLACK)
}

/// Registers the embedded font as plotters' `sans-serif` once per process.
fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
                .map_err(|_| "the embedded font assets/fonts/DejaVuSans.ttf is invalid".into())
        })
        .clone()
}

fn failed(path: &Path, message: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(message.to_string()),
    }
}

/// Draws `figure` and writes `out_dir/stem.png` and `out_dir/stem.svg`; returns both paths.
pub fn write_figure(
    figure: &impl Figure,
    out_dir: &Path,
    stem: &str,
) -> Result<[PathBuf; 2], Error> {
    let png_path = out_dir.join(format!("{stem}.png"));
    let svg_path = out_dir.join(format!("{stem}.svg"));
    register_font().map_err(|m| failed(&png_path, m))?;
    let (w, h) = figure.size();

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(&svg_path, e))?;
        figure.draw(&root).map_err(|e| failed(&svg_path, e))?;
        root.present().map_err(|e| failed(&svg_path, e))?;
    }

    let font = ab_glyph::FontRef::try_from_slice(FONT).map_err(|e| failed(&png_path, e))?;
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let backend = BitMapBackend::with_buffer_and_format(&mut rgb, (w, h))
            .map_err(|e| failed(&png_path, e))?;
        let root = Raster::new(backend, font).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(&png_path, e))?;
        figure.draw(&root).map_err(|e| failed(&png_path, e))?;
        root.present().map_err(|e| failed(&png_path, e))?;
    }
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new_with_quality(
            &mut png,
            image::codecs::png::CompressionType::Best,
            image::codecs::png::FilterType::Adaptive,
        ),
        &rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| failed(&png_path, e))?;

    write_atomic(&svg_path, svg.as_bytes())?;
    write_atomic(&png_path, &png)?;
    Ok([png_path, svg_path])
}

/// Axis-aligned bounds in the world XY plane, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Smallest x, m.
    pub x_min: f64,
    /// Largest x, m.
    pub x_max: f64,
    /// Smallest y, m.
    pub y_min: f64,
    /// Largest y, m.
    pub y_max: f64,
}

impl Bounds {
    /// The bounds of `points` (finite ones), or `None` when there is none.
    pub fn of(points: impl IntoIterator<Item = (f64, f64)>) -> Option<Self> {
        let mut b: Option<Self> = None;
        for (x, y) in points {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let one = Self {
                x_min: x,
                x_max: x,
                y_min: y,
                y_max: y,
            };
            b = Some(b.map_or(one, |b| b.union(&one)));
        }
        b
    }

    /// The smallest bounds holding both.
    pub fn union(&self, o: &Self) -> Self {
        Self {
            x_min: self.x_min.min(o.x_min),
            x_max: self.x_max.max(o.x_max),
            y_min: self.y_min.min(o.y_min),
            y_max: self.y_max.max(o.y_max),
        }
    }

    /// Whether the two overlap.
    pub fn intersects(&self, o: &Self) -> bool {
        self.x_min <= o.x_max
            && o.x_min <= self.x_max
            && self.y_min <= o.y_max
            && o.y_min <= self.y_max
    }

    /// Grown by `m` metres on every side.
    pub fn padded(&self, m: f64) -> Self {
        Self {
            x_min: self.x_min - m,
            x_max: self.x_max + m,
            y_min: self.y_min - m,
            y_max: self.y_max + m,
        }
    }

    fn width(&self) -> f64 {
        (self.x_max - self.x_min).max(1e-6)
    }

    fn height(&self) -> f64 {
        (self.y_max - self.y_min).max(1e-6)
    }
}

/// Pixels around the plotting area of a map: caption, axis labels, margins.
const MAP_LEFT_PX: u32 = 75;
const MAP_BOTTOM_PX: u32 = 55;
/// Pixels above a map's plotting area (its caption).
pub const MAP_TOP_PX: u32 = 45;
const MAP_RIGHT_PX: u32 = 25;

/// A map's frame: world bounds widened so that one metre spans as many pixels on x as on
/// y, and the figure size that holds them with the caption and axis labels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapFrame {
    /// The world bounds drawn.
    pub bounds: Bounds,
    /// Figure width and height, pixels.
    pub size_px: (u32, u32),
}

impl MapFrame {
    /// A frame for `bounds`, the plotting area at most `max_px` wide and high.
    pub fn new(bounds: Bounds, max_px: (u32, u32)) -> Self {
        let (max_w, max_h) = (f64::from(max_px.0), f64::from(max_px.1));
        let scale = (max_w / bounds.width()).min(max_h / bounds.height()); // px per metre
        // A very flat or very tall world gets a plotting area no thinner than this.
        let min_side = 0.3 * max_w.min(max_h);
        let (w, h) = (
            (bounds.width() * scale).max(min_side),
            (bounds.height() * scale).max(min_side),
        );
        let (cx, cy) = (
            0.5 * (bounds.x_min + bounds.x_max),
            0.5 * (bounds.y_min + bounds.y_max),
        );
        let (hx, hy) = (0.5 * w / scale, 0.5 * h / scale);
        Self {
            bounds: Bounds {
                x_min: cx - hx,
                x_max: cx + hx,
                y_min: cy - hy,
                y_max: cy + hy,
            },
            size_px: (
                w.round() as u32 + MAP_LEFT_PX + MAP_RIGHT_PX,
                h.round() as u32 + MAP_TOP_PX + MAP_BOTTOM_PX,
            ),
        }
    }

    /// A chart on `root` with this frame's ranges, a caption and axes labelled in metres.
    pub fn chart<'a, DB: DrawingBackend>(
        &self,
        root: &'a DrawingArea<DB, Shift>,
        caption: &str,
    ) -> Result<MapChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
        let b = self.bounds;
        let mut chart = ChartBuilder::on(root)
            .caption(caption, text(18))
            .margin_top(8)
            .margin_right(MAP_RIGHT_PX)
            .x_label_area_size(MAP_BOTTOM_PX - 8)
            .y_label_area_size(MAP_LEFT_PX)
            .build_cartesian_2d(b.x_min..b.x_max, b.y_min..b.y_max)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style(text(13))
            .axis_desc_style(text(15))
            .max_light_lines(1)
            .light_line_style(GRID_LIGHT)
            .bold_line_style(GRID)
            .draw()?;
        Ok(chart)
    }
}

/// How a legend entry is marked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mark {
    /// A line of this colour and width, pixels; dashed or solid.
    Line(RGBColor, u32, bool),
    /// A filled dot.
    Dot(RGBColor),
    /// A filled patch (an area: a road, an obstacle).
    Patch(RGBColor),
}

/// A legend drawn in its own strip beside the chart, so it never hides data.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Legend(pub Vec<(String, Mark)>);

impl Legend {
    /// Adds an entry.
    pub fn add(&mut self, label: impl Into<String>, mark: Mark) {
        self.0.push((label.into(), mark));
    }

    /// The strip's width for these labels, pixels.
    pub fn width_px(&self) -> u32 {
        let chars = self
            .0
            .iter()
            .map(|(l, _)| l.chars().count())
            .max()
            .unwrap_or(0);
        (chars as u32 * 15 / 2 + 55).clamp(120, 420)
    }

    /// Draws the entries top-down on `area`, starting `top_px` below its top.
    pub fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        top_px: i32,
    ) -> DrawResult<DB> {
        for (i, (label, mark)) in self.0.iter().enumerate() {
            let y = top_px + 22 * i as i32;
            let (x0, x1) = (10, 34);
            match *mark {
                Mark::Line(color, width, dashed) => {
                    let style = color.stroke_width(width);
                    if dashed {
                        for k in (x0..x1).step_by(8) {
                            area.draw(&PathElement::new(
                                vec![(k, y), ((k + 5).min(x1), y)],
                                style,
                            ))?;
                        }
                    } else {
                        area.draw(&PathElement::new(vec![(x0, y), (x1, y)], style))?;
                    }
                }
                Mark::Dot(color) => area.draw(&Circle::new((22, y), 5, color.filled()))?,
                Mark::Patch(color) => {
                    area.draw(&Rectangle::new([(x0, y - 6), (x1, y + 6)], color.filled()))?
                }
            }
            area.draw(&Text::new(
                label.clone(),
                (x1 + 8, y),
                text(13).pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Left,
                    plotters::style::text_anchor::VPos::Center,
                )),
            ))?;
        }
        Ok(())
    }
}

/// `color` drawn with opacity `alpha` over white.
pub fn faded(color: RGBColor, alpha: f64) -> RGBColor {
    let f = |c: u8| (alpha * f64::from(c) + (1.0 - alpha) * 255.0).round() as u8;
    RGBColor(f(color.0), f(color.1), f(color.2))
}

/// Linear RGB in [0, 1] (scenario colours) to sRGB bytes.
pub fn srgb(linear: [f32; 3]) -> RGBColor {
    let c = |v: f32| {
        let v = v.clamp(0.0, 1.0);
        let s = if v <= 0.003_130_8 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round() as u8
    };
    RGBColor(c(linear[0]), c(linear[1]), c(linear[2]))
}
