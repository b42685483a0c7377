//! Top views in the world XY plane, equal metres on both axes:
//!
//! - [`RobotMap`]: a wheeled robot's trajectory over the map (walls and obstacles at their
//!   t = 0 poses), start S, goal G, and the path it was given: its global plans when the run
//!   was recorded (`run.mcap`), or its waypoints (binary-segnet-mobile-robot.txt Figures 13
//!   and 15);
//! - [`RoadMap`]: a quadrotor's ground track over the road and its centre line
//!   (edrsnet-uav-road-following.txt Figure 11).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use roboloop_sim::{RoadWorld, SemanticClass};

use crate::tools::plot::canvas::{
    Bounds, DrawResult, Figure, Legend, MAP_TOP_PX, MapFrame, Mark, PLANNED, REFERENCE, SECONDARY,
    TRAJECTORY, faded, srgb, text,
};
use crate::tools::plot::scene::{Footprint, road_outline};

/// Walls.
const WALL: RGBColor = RGBColor(90, 90, 90);
/// The road surface.
const ROAD: RGBColor = RGBColor(205, 205, 205);

/// Largest plotting area of a map, pixels.
const MAP_MAX_PX: (u32, u32) = (900, 620);

/// The goal disc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Goal {
    /// Centre, world (x, y), m.
    pub centre_m: (f64, f64),
    /// Radius, m.
    pub radius_m: f64,
}

/// A wheeled robot's trajectory over its map.
#[derive(Clone, Debug)]
pub struct RobotMap {
    /// The caption.
    pub caption: String,
    /// Ground-truth positions, one per trace row, m.
    pub trajectory: Vec<(f64, f64)>,
    /// Odometry estimates, one per trace row, m.
    pub odometry: Vec<(f64, f64)>,
    /// Walls and obstacles near the trajectory.
    pub footprints: Vec<Footprint>,
    /// The goal, when the model is known.
    pub goal: Option<Goal>,
    /// Global plans in order (the last one drawn strongest), m.
    pub plans: Vec<Vec<(f64, f64)>>,
    /// Start, waypoints and goal of a waypoint follower, m.
    pub waypoints: Vec<(f64, f64)>,
    frame: MapFrame,
}

impl RobotMap {
    /// A map around `trajectory`: everything given is drawn; of `footprints`, those within
    /// a metre of the robot's reach.
    pub fn new(
        caption: String,
        trajectory: Vec<(f64, f64)>,
        odometry: Vec<(f64, f64)>,
        footprints: Vec<Footprint>,
        goal: Option<Goal>,
        plans: Vec<Vec<(f64, f64)>>,
        waypoints: Vec<(f64, f64)>,
    ) -> Option<Self> {
        let goal_points = goal.iter().flat_map(|g| {
            let (x, y) = g.centre_m;
            [
                (x - g.radius_m, y - g.radius_m),
                (x + g.radius_m, y + g.radius_m),
            ]
        });
        let reach = Bounds::of(
            trajectory
                .iter()
                .copied()
                .chain(goal_points)
                .chain(plans.iter().flatten().copied())
                .chain(waypoints.iter().copied()),
        )?;
        let near = reach.padded(1.0);
        let footprints: Vec<Footprint> = footprints
            .into_iter()
            .filter(|f| f.bounds().is_some_and(|b| b.intersects(&near)))
            .collect();
        let all = footprints
            .iter()
            .filter_map(Footprint::bounds)
            .fold(reach, |a, b| a.union(&b));
        let margin = 0.03 * (all.x_max - all.x_min).max(all.y_max - all.y_min);
        let frame = MapFrame::new(all.padded(margin.max(0.05)), MAP_MAX_PX);
        Some(Self {
            caption,
            trajectory,
            odometry,
            footprints,
            goal,
            plans,
            waypoints,
            frame,
        })
    }
}

fn draw_footprints<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    chart: &mut ChartContext<'_, DB, CT>,
    footprints: &[Footprint],
) -> DrawResult<DB> {
    for f in footprints {
        let wall = f.class == SemanticClass::Wall;
        let color = if wall { WALL } else { srgb(f.color) };
        chart.draw_series(std::iter::once(Polygon::new(
            f.outline.clone(),
            color.mix(if wall { 0.9 } else { 0.55 }).filled(),
        )))?;
        let mut closed = f.outline.clone();
        closed.extend(f.outline.first().copied());
        chart.draw_series(std::iter::once(PathElement::new(
            closed,
            color.stroke_width(1),
        )))?;
        if let Some(end) = &f.patrol_end {
            let mut closed = end.clone();
            closed.extend(end.first().copied());
            chart.draw_series(DashedLineSeries::new(closed, 4, 3, color.stroke_width(1)))?;
        }
        if !wall {
            let (x, y) = f.centre();
            chart.draw_series(std::iter::once(Text::new(
                f.name.clone(),
                (x, y),
                text(12).pos(Pos::new(HPos::Center, VPos::Center)),
            )))?;
        }
    }
    Ok(())
}

fn disc(centre: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..=48)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 48.0;
            (centre.0 + r * a.cos(), centre.1 + r * a.sin())
        })
        .collect()
}

fn label_at<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    chart: &mut ChartContext<'_, DB, CT>,
    at: (f64, f64),
    label: &str,
    color: RGBColor,
) -> DrawResult<DB> {
    chart.draw_series(std::iter::once(
        EmptyElement::at(at)
            + Circle::new((0, 0), 5, color.filled())
            + Text::new(label.to_string(), (7, -18), text(16)),
    ))?;
    Ok(())
}

impl RobotMap {
    /// Earlier plans and the last one.
    fn earlier_plans(&self) -> usize {
        self.plans.len().saturating_sub(1)
    }

    fn legend(&self) -> Legend {
        let mut legend = Legend::default();
        legend.add(
            "trajectory (ground truth)",
            Mark::Line(TRAJECTORY, 2, false),
        );
        if !self.odometry.is_empty() {
            legend.add("odometry", Mark::Line(SECONDARY, 1, true));
        }
        if !self.plans.is_empty() {
            legend.add("last global plan (run.mcap)", Mark::Line(PLANNED, 2, true));
        }
        if self.plans.len() > 1 {
            let n = self.earlier_plans();
            legend.add(
                format!("{n} earlier global plans"),
                Mark::Line(faded(REFERENCE, 0.35), 1, true),
            );
        }
        if !self.waypoints.is_empty() {
            legend.add("waypoints given", Mark::Line(REFERENCE, 1, true));
        }
        if let Some(g) = self.goal {
            legend.add(
                format!("goal G, radius {:.2} m", g.radius_m),
                Mark::Patch(faded(PLANNED, 0.25)),
            );
        }
        legend.add("start S", Mark::Dot(TRAJECTORY));
        if self
            .footprints
            .iter()
            .any(|f| f.class == SemanticClass::Wall)
        {
            legend.add("wall", Mark::Patch(WALL));
        }
        if self.footprints.iter().any(|f| f.patrol_end.is_some()) {
            legend.add("patrol end", Mark::Line(SECONDARY, 1, true));
        }
        legend
    }
}

impl Figure for RobotMap {
    fn size(&self) -> (u32, u32) {
        let (w, h) = self.frame.size_px;
        (w + self.legend().width_px(), h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let (map_area, legend_area) = root.split_horizontally(self.frame.size_px.0);
        let mut chart = self.frame.chart(&map_area, &self.caption)?;
        draw_footprints(&mut chart, &self.footprints)?;
        if let Some(g) = self.goal {
            chart.draw_series(std::iter::once(Polygon::new(
                disc(g.centre_m, g.radius_m),
                PLANNED.mix(0.25).filled(),
            )))?;
        }
        let last = self.earlier_plans();
        for (i, plan) in self.plans.iter().enumerate() {
            let style = if i == last {
                PLANNED.stroke_width(2)
            } else {
                REFERENCE.mix(0.35).stroke_width(1)
            };
            chart.draw_series(DashedLineSeries::new(plan.clone(), 6, 4, style))?;
        }
        if !self.waypoints.is_empty() {
            chart.draw_series(DashedLineSeries::new(
                self.waypoints.clone(),
                6,
                4,
                REFERENCE.stroke_width(1),
            ))?;
        }
        if !self.odometry.is_empty() {
            chart.draw_series(DashedLineSeries::new(
                self.odometry.clone(),
                3,
                3,
                SECONDARY.stroke_width(1),
            ))?;
        }
        chart.draw_series(LineSeries::new(
            self.trajectory.clone(),
            TRAJECTORY.stroke_width(2),
        ))?;
        if let Some(&s) = self.trajectory.first() {
            label_at(&mut chart, s, "S", TRAJECTORY)?;
        }
        if let Some(g) = self.goal {
            label_at(&mut chart, g.centre_m, "G", PLANNED)?;
        }
        self.legend().draw(&legend_area, MAP_TOP_PX as i32 + 10)
    }
}

/// A quadrotor's ground track over the road.
#[derive(Clone, Debug)]
pub struct RoadMap {
    /// The caption.
    pub caption: String,
    /// Ground track, one per trace row, m.
    pub track: Vec<(f64, f64)>,
    /// The road surface polygon, m (empty when the road is unknown).
    pub surface: Vec<(f64, f64)>,
    /// The road's centre line, m.
    pub centre_line: Vec<(f64, f64)>,
    /// Road width, m.
    pub width_m: f64,
    frame: MapFrame,
}

impl RoadMap {
    /// The track over `road` (or alone when the road is unknown).
    pub fn new(caption: String, track: Vec<(f64, f64)>, road: Option<&RoadWorld>) -> Option<Self> {
        let (surface, centre_line, width_m) = match road {
            Some(r) => {
                let (s, c) = road_outline(r);
                (s, c, r.width_m)
            }
            None => (Vec::new(), Vec::new(), 0.0),
        };
        let b = Bounds::of(track.iter().chain(&surface).copied())?;
        let margin = 0.03 * (b.x_max - b.x_min).max(b.y_max - b.y_min);
        let frame = MapFrame::new(b.padded(margin.max(0.5)), MAP_MAX_PX);
        Some(Self {
            caption,
            track,
            surface,
            centre_line,
            width_m,
            frame,
        })
    }
}

impl RoadMap {
    fn legend(&self) -> Legend {
        let mut legend = Legend::default();
        legend.add("ground track", Mark::Line(TRAJECTORY, 2, false));
        legend.add("start S, end E", Mark::Dot(TRAJECTORY));
        if !self.surface.is_empty() {
            legend.add("road centre line", Mark::Line(REFERENCE, 2, true));
            legend.add(
                format!("road, {:.1} m wide", self.width_m),
                Mark::Patch(ROAD),
            );
        }
        legend
    }
}

impl Figure for RoadMap {
    fn size(&self) -> (u32, u32) {
        let (w, h) = self.frame.size_px;
        (w + self.legend().width_px(), h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let (map_area, legend_area) = root.split_horizontally(self.frame.size_px.0);
        let mut chart = self.frame.chart(&map_area, &self.caption)?;
        if !self.surface.is_empty() {
            chart.draw_series(std::iter::once(Polygon::new(
                self.surface.clone(),
                ROAD.filled(),
            )))?;
            chart.draw_series(DashedLineSeries::new(
                self.centre_line.clone(),
                8,
                5,
                REFERENCE.stroke_width(2),
            ))?;
        }
        chart.draw_series(LineSeries::new(
            self.track.clone(),
            TRAJECTORY.stroke_width(2),
        ))?;
        if let Some(&s) = self.track.first() {
            label_at(&mut chart, s, "S", TRAJECTORY)?;
        }
        if let Some(&e) = self.track.last() {
            label_at(&mut chart, e, "E", TRAJECTORY)?;
        }
        self.legend().draw(&legend_area, MAP_TOP_PX as i32 + 10)
    }
}
