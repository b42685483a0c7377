//! The map behind a trajectory: each wall's and obstacle's footprint on the floor, and a
//! road's surface, from the compiled model (t = 0 poses, after randomisation).
//!
//! A footprint is the convex hull of the shape's outline projected onto the world XY plane:
//! exact for boxes, cylinders, balls and capsules (polygonised at 32 points a circle),
//! the convex hull of the vertices for a mesh.

use nalgebra::{Point3, Vector2, Vector3};
use roboloop_sim::{Motion, RoadWorld, SemanticClass, ShapeSpec, StaticObject};

use crate::engine::model::Model;
use crate::tools::plot::canvas::Bounds;

/// Points per polygonised circle.
const CIRCLE_POINTS: usize = 32;

/// Points in the world XY plane, m.
pub type Polyline = Vec<(f64, f64)>;

/// One object's footprint on the floor.
#[derive(Clone, Debug, PartialEq)]
pub struct Footprint {
    /// The object's name.
    pub name: String,
    /// Wall or obstacle (or table, workpiece).
    pub class: SemanticClass,
    /// Its colour, linear RGB (the scenario's).
    pub color: [f32; 3],
    /// The outline at t = 0, world (x, y), m, counter-clockwise.
    pub outline: Vec<(f64, f64)>,
    /// For a patrolling obstacle, the outline at the far end of its patrol.
    pub patrol_end: Option<Vec<(f64, f64)>>,
}

impl Footprint {
    /// The outline's bounds.
    pub fn bounds(&self) -> Option<Bounds> {
        Bounds::of(
            self.outline
                .iter()
                .chain(self.patrol_end.iter().flatten())
                .copied(),
        )
    }

    /// The outline's centroid (vertex mean), m.
    pub fn centre(&self) -> (f64, f64) {
        let n = self.outline.len().max(1) as f64;
        let (sx, sy) = self
            .outline
            .iter()
            .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
        (sx / n, sy / n)
    }
}

/// The footprints of every wall, obstacle, table and workpiece of `model` (not the floor,
/// the road, its terrain or the robots).
pub fn footprints(model: &Model) -> Vec<Footprint> {
    model
        .objects
        .iter()
        .filter(|o| {
            matches!(
                o.class,
                SemanticClass::Obstacle
                    | SemanticClass::Wall
                    | SemanticClass::Table
                    | SemanticClass::Workpiece
            )
        })
        .filter_map(footprint)
        .collect()
}

fn footprint(o: &StaticObject) -> Option<Footprint> {
    let pose = o.world_from_object;
    let mut points: Vec<(f64, f64)> = Vec::new();
    let mut world = |p: Vector3<f64>| {
        let q = pose * Point3::from(p);
        points.push((q.x, q.y));
    };
    let circle = |r: f64, k: usize| {
        let a = k as f64 * std::f64::consts::TAU / CIRCLE_POINTS as f64;
        (r * a.cos(), r * a.sin())
    };
    match &o.shape {
        ShapeSpec::Box { half_extents_m: h } => {
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    for sz in [-1.0, 1.0] {
                        world(Vector3::new(sx * h[0], sy * h[1], sz * h[2]));
                    }
                }
            }
        }
        ShapeSpec::Cylinder {
            radius_m,
            half_height_m,
        } => {
            for z in [-half_height_m, *half_height_m] {
                for k in 0..CIRCLE_POINTS {
                    let (x, y) = circle(*radius_m, k);
                    world(Vector3::new(x, y, z));
                }
            }
        }
        ShapeSpec::Ball { radius_m } | ShapeSpec::Capsule { radius_m, .. } => {
            // A sphere (or each end of a capsule) projects to a circle around its centre.
            let half = match &o.shape {
                ShapeSpec::Capsule { half_height_m, .. } => *half_height_m,
                _ => 0.0,
            };
            for z in [-half, half] {
                let c = pose * Point3::new(0.0, 0.0, z);
                for k in 0..CIRCLE_POINTS {
                    let (x, y) = circle(*radius_m, k);
                    points.push((c.x + x, c.y + y));
                }
            }
        }
        ShapeSpec::Mesh { .. } => {
            for v in o
                .mesh
                .as_ref()
                .map(|m| m.vertices.as_slice())
                .unwrap_or(&[])
            {
                world(Vector3::from(*v));
            }
        }
    }
    let outline = convex_hull(points);
    if outline.len() < 3 {
        return None;
    }
    let patrol_end = o.motion.as_ref().map(|m| match m {
        Motion::Patrol { to_m, .. } => {
            let start = pose.translation.vector;
            let (dx, dy) = (to_m[0] - start.x, to_m[1] - start.y);
            outline.iter().map(|(x, y)| (x + dx, y + dy)).collect()
        }
    });
    Some(Footprint {
        name: o.name.clone(),
        class: o.class,
        color: o.appearance.color,
        outline,
        patrol_end,
    })
}

/// The convex hull of `points`, counter-clockwise (Andrew's monotone chain).
pub fn convex_hull(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.retain(|(x, y)| x.is_finite() && y.is_finite());
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let ordered: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in ordered {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop(); // the last point of each chain starts the other
    }
    hull
}

/// A road's surface as a polygon (left edge forward, right edge back) and its centre line,
/// world (x, y), m.
pub fn road_outline(road: &RoadWorld) -> (Polyline, Polyline) {
    let points = road.centreline.points();
    let half = 0.5 * road.width_m;
    let mut left = Vec::with_capacity(points.len());
    let mut right = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        let prev = points[i.saturating_sub(1)];
        let next = points[(i + 1).min(points.len() - 1)];
        let d = next - prev;
        let normal = if d.norm() > 0.0 {
            Vector2::new(-d.y, d.x) / d.norm()
        } else {
            Vector2::zeros()
        };
        let (l, r) = (p + normal * half, p - normal * half);
        left.push((l.x, l.y));
        right.push((r.x, r.y));
    }
    left.extend(right.into_iter().rev());
    let centre = points.iter().map(|p| (p.x, p.y)).collect();
    (left, centre)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hull_of_a_square_with_an_inner_point_is_the_square() {
        let hull = convex_hull(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (0.5, 0.5),
            (1.0, 1.0),
            (0.0, 1.0),
        ]);
        assert_eq!(hull, vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
    }
}
