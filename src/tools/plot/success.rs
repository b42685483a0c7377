//! A batch's success rate per (scenario, configuration) with its Wilson 95 % interval as
//! an error bar (peg-in-hole-segmentation.txt Figure 17), one horizontal bar a row of
//! `summary.json`, first row on top; bars lie down so long configuration labels fit.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::tools::batch::Summary;
use crate::tools::plot::canvas::{DrawResult, Figure, GRID, GRID_LIGHT, REFERENCE, text};

/// One bar.
#[derive(Clone, Debug, PartialEq)]
pub struct Bar {
    /// Scenario and configuration.
    pub label: String,
    /// Success rate, percent.
    pub rate_pct: f64,
    /// Wilson 95 % interval, percent.
    pub ci95_pct: [f64; 2],
    /// Runs.
    pub runs: usize,
    /// Runs that ended in error.
    pub errors: usize,
}

/// The success-rate figure.
#[derive(Clone, Debug, PartialEq)]
pub struct SuccessRates {
    /// The caption.
    pub caption: String,
    /// Top to bottom.
    pub bars: Vec<Bar>,
}

/// `path.to.field=value` shortened to `field=value`, per assignment.
fn short_config(config: &str) -> String {
    config
        .split(';')
        .map(|a| match a.split_once('=') {
            Some((path, value)) => {
                let field = path.rsplit('.').next().unwrap_or(path);
                format!("{field}={value}")
            }
            None => a.to_string(),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

impl SuccessRates {
    /// One bar per row of `summary`.
    pub fn new(summary: &Summary, caption: String) -> Self {
        let bars = summary
            .groups
            .iter()
            .map(|g| {
                let stem = Path::new(&g.scenario)
                    .file_stem()
                    .map_or_else(|| g.scenario.clone(), |s| s.to_string_lossy().into_owned());
                let label = if g.config.is_empty() {
                    stem
                } else {
                    format!("{stem}: {}", short_config(&g.config))
                };
                Bar {
                    label,
                    rate_pct: 100.0 * g.success_rate,
                    ci95_pct: g.success_rate_ci95.map(|v| 100.0 * v),
                    runs: g.runs,
                    errors: g.errors,
                }
            })
            .collect();
        Self { caption, bars }
    }

    fn label_px(&self) -> u32 {
        let chars = self
            .bars
            .iter()
            .map(|b| b.label.chars().count())
            .max()
            .unwrap_or(0);
        (chars as u32 * 8 + 20).clamp(80, 520)
    }
}

/// Height of one bar's row, pixels.
const ROW_PX: u32 = 46;
/// Width of the column right of the bars that gives each rate in numbers, pixels.
const NOTE_PX: u32 = 210;

impl Figure for SuccessRates {
    fn size(&self) -> (u32, u32) {
        (
            self.label_px() + 620 + NOTE_PX,
            120 + ROW_PX * self.bars.len().max(1) as u32,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let n = self.bars.len().max(1);
        // Row i of the summary is centred at y = n - 1 - i, so the first row is on top.
        let row = |i: usize| (n - 1 - i) as f64;
        let mut chart = ChartBuilder::on(root)
            .caption(self.caption.as_str(), text(18))
            .margin(10)
            .margin_right(NOTE_PX)
            .x_label_area_size(45)
            .y_label_area_size(self.label_px())
            .build_cartesian_2d(0.0..100.0, -0.5..n as f64 - 0.5)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(0)
            .x_desc("success rate (%), Wilson 95 % interval")
            .label_style(text(13))
            .axis_desc_style(text(15))
            .max_light_lines(1)
            .light_line_style(GRID_LIGHT)
            .bold_line_style(GRID)
            .draw()?;
        chart.draw_series(self.bars.iter().enumerate().map(|(i, b)| {
            Rectangle::new(
                [(0.0, row(i) - 0.33), (b.rate_pct, row(i) + 0.33)],
                REFERENCE.mix(0.45).filled(),
            )
        }))?;
        chart.draw_series(self.bars.iter().enumerate().map(|(i, b)| {
            ErrorBar::new_horizontal(
                row(i),
                b.ci95_pct[0],
                b.rate_pct,
                b.ci95_pct[1],
                BLACK.stroke_width(2),
                12,
            )
        }))?;
        // Each row's label left of the axis, and its rate in numbers right of 100 %.
        for (i, b) in self.bars.iter().enumerate() {
            let errors = if b.errors > 0 {
                format!(", {} error(s)", b.errors)
            } else {
                String::new()
            };
            let numbers = format!(
                "{:.0} % [{:.0}, {:.0}], n = {}{errors}",
                b.rate_pct, b.ci95_pct[0], b.ci95_pct[1], b.runs
            );
            let (x, y) = chart.backend_coord(&(100.0, row(i)));
            let style = text(13).pos(Pos::new(HPos::Left, VPos::Center));
            root.draw(&Text::new(numbers, (x + 14, y), style))?;
            let (x, y) = chart.backend_coord(&(0.0, row(i)));
            let style = text(13).pos(Pos::new(HPos::Right, VPos::Center));
            root.draw(&Text::new(b.label.clone(), (x - 10, y), style))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_configuration_label_keeps_each_field_name_and_value() {
        assert_eq!(
            short_config(
                "robots[0].controller.tuning.max_speed_mps=0.2;robots[0].perception=GroundTruth"
            ),
            "max_speed_mps=0.2, perception=GroundTruth"
        );
    }
}
