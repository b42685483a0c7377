//! Quantities over time (or along the road), one panel under the other:
//!
//! - the steering-angle change delta_k = wrap(psi_k - psi_(k-1)) at the navigation control
//!   rate, the series whose statistics are `steering_angle_*` in the report
//!   (binary-segnet-mobile-robot.txt Figure 16 and its < 0.2 rad bound; README "Metrics");
//! - a quadrotor's signed distance from the road's centre line along the road;
//! - an arm's peg-tip height and filtered wrist force.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::tools::plot::canvas::{DrawResult, Figure, GRID, GRID_LIGHT, Legend, Mark, text};

/// One line of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// `(x, y)` points.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Also mark every point (for sampled series such as delta_k).
    pub markers: bool,
}

/// A horizontal reference line (a bound).
#[derive(Clone, Debug)]
pub struct Level {
    /// Legend text.
    pub label: String,
    /// Its y values (e.g. -0.2 and 0.2).
    pub values: Vec<f64>,
    /// Colour.
    pub color: RGBColor,
}

/// One chart: its axis titles, lines and levels.
#[derive(Clone, Debug)]
pub struct Panel {
    /// x axis title with its unit.
    pub x_desc: String,
    /// y axis title with its unit.
    pub y_desc: String,
    /// The lines.
    pub series: Vec<Series>,
    /// The levels.
    pub levels: Vec<Level>,
}

/// Panels stacked vertically under one caption.
#[derive(Clone, Debug)]
pub struct Panels {
    /// The caption.
    pub caption: String,
    /// Top to bottom.
    pub panels: Vec<Panel>,
}

/// Width of a panel figure, and height of one panel, pixels.
const PANEL_PX: (u32, u32) = (900, 300);
/// Height of the caption above the first panel, pixels.
const CAPTION_PX: u32 = 35;

fn range(values: impl Iterator<Item = f64>, include_zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    lo -= pad;
    hi += pad;
    (lo, hi)
}

impl Panel {
    fn legend(&self) -> Legend {
        let mut legend = Legend::default();
        for s in &self.series {
            legend.add(s.label.as_str(), Mark::Line(s.color, 2, false));
        }
        for l in &self.levels {
            legend.add(l.label.as_str(), Mark::Line(l.color, 1, true));
        }
        legend
    }

    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        caption: Option<&str>,
        legend_px: u32,
    ) -> DrawResult<DB> {
        let (w, _) = area.dim_in_pixel();
        let (area, legend_area) = area.split_horizontally(w.saturating_sub(legend_px));
        let (x0, x1) = range(
            self.series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.0)),
            false,
        );
        let (y0, y1) = range(
            self.series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1))
                .chain(self.levels.iter().flat_map(|l| l.values.iter().copied())),
            true,
        );
        let mut builder = ChartBuilder::on(&area);
        if let Some(c) = caption {
            builder.caption(c, text(18));
        }
        let mut chart = builder
            .margin(8)
            .margin_right(25)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(self.x_desc.as_str())
            .y_desc(self.y_desc.as_str())
            .label_style(text(13))
            .axis_desc_style(text(15))
            .max_light_lines(1)
            .light_line_style(GRID_LIGHT)
            .bold_line_style(GRID)
            .draw()?;
        for level in &self.levels {
            for v in &level.values {
                chart.draw_series(DashedLineSeries::new(
                    vec![(x0, *v), (x1, *v)],
                    6,
                    4,
                    level.color.stroke_width(1),
                ))?;
            }
        }
        for s in &self.series {
            let style = s.color.stroke_width(if s.markers { 1 } else { 2 });
            chart.draw_series(LineSeries::new(s.points.clone(), style))?;
            if s.markers {
                let color = s.color;
                chart.draw_series(s.points.iter().map(|p| Circle::new(*p, 2, color.filled())))?;
            }
        }
        let top = if caption.is_some() {
            CAPTION_PX as i32
        } else {
            0
        } + 20;
        self.legend().draw(&legend_area, top)
    }
}

impl Panels {
    fn legend_px(&self) -> u32 {
        self.panels
            .iter()
            .map(|p| p.legend().width_px())
            .max()
            .unwrap_or(0)
    }
}

impl Figure for Panels {
    fn size(&self) -> (u32, u32) {
        let n = self.panels.len().max(1) as u32;
        (PANEL_PX.0 + self.legend_px(), PANEL_PX.1 * n + CAPTION_PX)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        // The first panel also holds the caption.
        let legend_px = self.legend_px();
        let mut rest = root.clone();
        for (i, panel) in self.panels.iter().enumerate() {
            let caption = (i == 0).then_some(self.caption.as_str());
            if i + 1 == self.panels.len() {
                panel.draw(&rest, caption, legend_px)?;
            } else {
                let height = PANEL_PX.1 + if i == 0 { CAPTION_PX } else { 0 };
                let (area, below) = rest.split_vertically(height);
                panel.draw(&area, caption, legend_px)?;
                rest = below;
            }
        }
        Ok(())
    }
}

/// Headings sampled where the navigation controller sampled them, and their changes.
#[derive(Clone, Debug, PartialEq)]
pub struct Steering {
    /// `(t, psi_k)`, seconds and radians.
    pub heading: Vec<(f64, f64)>,
    /// `(t, delta_k)`, delta_k = wrap(psi_k - psi_(k-1)) to (-pi, pi], at the later sample.
    pub change: Vec<(f64, f64)>,
}

impl Steering {
    /// The changes of the headings `(t, psi)`.
    pub fn of(heading: Vec<(f64, f64)>) -> Self {
        let change = heading
            .windows(2)
            .map(|w| {
                (
                    w[1].0,
                    roboloop_control::messages::wrap_angle(w[1].1 - w[0].1),
                )
            })
            .collect();
        Self { heading, change }
    }

    /// max |delta_k|, rad (`steering_angle_max_change_rad`).
    pub fn max_abs_change_rad(&self) -> f64 {
        self.change.iter().fold(0.0, |m, (_, d)| m.max(d.abs()))
    }
}

/// The rows to sample: those at steps `n` with `n % period == 0` and `n < end_step` (the
/// controller runs at the start of step `n`, on the pose the row after step `n - 1`
/// holds). `None` when the trace does not hold every such row (its period does not divide
/// the controller's).
pub fn control_rows(
    t_secs: &[f64],
    dt_secs: f64,
    period: u64,
    trace_period: u64,
    end_step: u64,
) -> Option<Vec<usize>> {
    if period == 0 || trace_period == 0 || !period.is_multiple_of(trace_period) {
        return None;
    }
    Some(
        t_secs
            .iter()
            .enumerate()
            .filter(|(_, t)| {
                let n = (*t / dt_secs).round() as u64;
                n.is_multiple_of(period) && n < end_step
            })
            .map(|(i, _)| i)
            .collect(),
    )
}
