//! A road on grass for the quadrotor's road-following task: the centre line, the metrics
//! that use it (cross-track error, progress) and the static objects that draw it.
//!
//! The road is given by its centre line: an explicit polyline ([`RoadSpec::points_m`]) or a
//! seeded parametric one (a straight lead-in, then `num_curves` gentle curves with a
//! smooth raised-cosine curvature profile, so the heading and its rate are continuous).
//!
//! Objects ([`RoadWorld::objects`]): one ground box of class [`SemanticClass::Terrain`]
//! with the `Grass` texture whose top face is z = 0, and the road surface of class
//! [`SemanticClass::Road`] with the `RoadMarkings` texture: thin boxes along the centre-line
//! chords plus flat discs (radius = half the width) at every joint between chords. The
//! union of chord rectangles and joint discs is exactly the set of points within half the
//! width of the chord polyline, so the outer side of a bend has no wedge gap; the discs sit
//! 1 mm lower than the boxes and consecutive boxes alternate 1 mm in height, so overlaps
//! never z-fight. Boxes are one dash period (`2 * marking_offset_m`) long, so the dashed
//! centre line continues from box to box.
//!
//! Frames and units: world frame, Z up, metres, radians; headings counter-clockwise from +X.
//! The metrics are planar (x, y).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use rapier3d::prelude::ColliderHandle;
use serde::{Deserialize, Serialize};

use crate::appearance::{Appearance, SemanticClass, TextureKind};
use crate::error::SimError;
use crate::shapes::ShapeSpec;
use crate::world::{SimWorld, StaticObject};

/// A road scenario. Lengths in metres, angles in degrees, colours linear RGB.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadSpec {
    /// Explicit centre line, world (x, y), m. Empty (the default): the parametric road below.
    pub points_m: Vec<[f64; 2]>,
    /// Total centre-line length of the parametric road, m (150: the paper's flight).
    pub length_m: f64,
    /// Road width, m (5).
    pub width_m: f64,
    /// Seed of the parametric road's curves.
    pub seed: u64,
    /// Start of the parametric road, world (x, y), m ((0, 0)).
    pub origin_m: [f64; 2],
    /// Heading at the start of the parametric road, degrees counter-clockwise from +X (0).
    pub start_heading_deg: f64,
    /// Straight lead-in before the first curve, m (15).
    pub lead_in_m: f64,
    /// Number of curves after the lead-in (3).
    pub num_curves: usize,
    /// Smallest radius of curvature anywhere on the road, m (35).
    pub min_radius_m: f64,
    /// Heading change of one curve, degrees: drawn uniformly from this range, with a random
    /// sign ([20, 50]).
    pub heading_change_deg: [f64; 2],
    /// Spacing of the centre-line samples of the parametric road, m (0.5).
    pub sample_spacing_m: f64,
    /// Distance from the centre to the painted edge lines, m; also the renderer's
    /// `texture_scale_m`, so dashes and gaps are this long (2.25).
    pub marking_offset_m: f64,
    /// Thickness of the road surface above the ground, m (0.02).
    pub thickness_m: f64,
    /// Grass around the road's bounding box, m (25).
    pub ground_margin_m: f64,
    /// Asphalt colour.
    pub road_color: [f32; 3],
    /// Paint colour.
    pub paint_color: [f32; 3],
    /// Grass colours (base, secondary).
    pub grass_colors: [[f32; 3]; 2],
    /// Grass texture period, m (1).
    pub grass_scale_m: f64,
    /// Texture of the ground around the road (`Grass`; `Soil` for bare earth).
    pub terrain_texture: TextureKind,
    /// Texture of the road surface (`RoadMarkings`: dashed centre line and solid edge
    /// lines in `paint_color`; `Asphalt` or `Soil` for a road without paint).
    pub surface_texture: TextureKind,
    /// Friction of road and ground (0.9).
    pub friction: f64,
}

impl Default for RoadSpec {
    fn default() -> Self {
        Self {
            points_m: Vec::new(),
            length_m: 150.0,
            width_m: 5.0,
            seed: 0,
            origin_m: [0.0, 0.0],
            start_heading_deg: 0.0,
            lead_in_m: 15.0,
            num_curves: 3,
            min_radius_m: 35.0,
            heading_change_deg: [20.0, 50.0],
            sample_spacing_m: 0.5,
            marking_offset_m: 2.25,
            thickness_m: 0.02,
            ground_margin_m: 25.0,
            road_color: [0.2, 0.2, 0.21],
            paint_color: [0.95, 0.95, 0.9],
            grass_colors: [[0.18, 0.42, 0.12], [0.35, 0.55, 0.18]],
            grass_scale_m: 1.0,
            terrain_texture: TextureKind::Grass,
            surface_texture: TextureKind::RoadMarkings,
            friction: 0.9,
        }
    }
}

/// Where a point lies relative to a [`Centreline`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CentrelineProjection {
    /// Arc length from the start to the closest centre-line point, m (the progress).
    pub arc_length_m: f64,
    /// Signed lateral offset, m: positive to the left of the direction of travel. Beyond the
    /// ends it is the offset from the extended end segment.
    pub lateral_m: f64,
    /// Distance to the closest centre-line point, m (equal to `|lateral_m|` except beyond
    /// the ends, where it includes the overshoot).
    pub distance_m: f64,
    /// The closest centre-line point, world (x, y), m.
    pub closest_m: Vector2<f64>,
    /// Road heading there, rad, counter-clockwise from +X.
    pub heading_rad: f64,
}

/// A road's centre line: a polyline in the world XY plane with its cumulative arc length.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Centreline {
    points: Vec<Vector2<f64>>,
    arc_m: Vec<f64>,
}

impl Centreline {
    /// A centre line through `points` (world x, y, m). Non-finite points and repeated
    /// points are dropped; `None` if fewer than two distinct points remain.
    pub fn new(points: impl IntoIterator<Item = Vector2<f64>>) -> Option<Self> {
        let mut kept: Vec<Vector2<f64>> = Vec::new();
        for p in points {
            if !(p.x.is_finite() && p.y.is_finite()) {
                continue;
            }
            if kept.last().is_some_and(|q| (p - q).norm() < 1e-9) {
                continue;
            }
            kept.push(p);
        }
        if kept.len() < 2 {
            return None;
        }
        let mut arc_m = Vec::with_capacity(kept.len());
        let mut s = 0.0;
        arc_m.push(0.0);
        for w in kept.windows(2) {
            s += (w[1] - w[0]).norm();
            arc_m.push(s);
        }
        Some(Self {
            points: kept,
            arc_m,
        })
    }

    /// The polyline's vertices, world (x, y), m.
    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points
    }

    /// Total length, m.
    pub fn length_m(&self) -> f64 {
        self.arc_m.last().copied().unwrap_or(0.0)
    }

    /// Index of the segment holding arc length `s` (clamped).
    fn segment_at(&self, s: f64) -> usize {
        let last = self.points.len() - 2;
        match self.arc_m.binary_search_by(|a| a.total_cmp(&s)) {
            Ok(i) => i.min(last),
            Err(i) => i.saturating_sub(1).min(last),
        }
    }

    /// The centre-line point at arc length `s_m` (clamped to the ends), world (x, y), m.
    pub fn point_at(&self, s_m: f64) -> Vector2<f64> {
        let s = if s_m.is_finite() {
            s_m.clamp(0.0, self.length_m())
        } else {
            0.0
        };
        let i = self.segment_at(s);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let len = self.arc_m[i + 1] - self.arc_m[i];
        let t = if len > 0.0 {
            ((s - self.arc_m[i]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        a + (b - a) * t
    }

    /// Road heading at arc length `s_m` (that of the segment holding it), rad.
    pub fn heading_at(&self, s_m: f64) -> f64 {
        let i = self.segment_at(if s_m.is_finite() { s_m } else { 0.0 });
        let d = self.points[i + 1] - self.points[i];
        d.y.atan2(d.x)
    }

    /// Where `p` (world x, y, m) lies relative to the whole centre line.
    pub fn project(&self, p: Vector2<f64>) -> CentrelineProjection {
        self.project_in(p, 0, self.points.len() - 1)
    }

    /// Like [`Centreline::project`], searching only the part within `window_m` of arc
    /// length `hint_m` (for a road that comes back near itself; the previous progress is
    /// a good hint).
    pub fn project_near(
        &self,
        p: Vector2<f64>,
        hint_m: f64,
        window_m: f64,
    ) -> CentrelineProjection {
        let w = window_m.abs();
        let first = self.segment_at(hint_m - w);
        let last = (self.segment_at(hint_m + w) + 1).min(self.points.len() - 1);
        self.project_in(p, first, last)
    }

    /// Unsigned lateral distance of `p` to the centre line, m: the cross-track error.
    pub fn cross_track_m(&self, p: Vector2<f64>) -> f64 {
        self.project(p).distance_m
    }

    /// Progress of `p` along the road: the arc length of its closest point, m.
    pub fn progress_m(&self, p: Vector2<f64>) -> f64 {
        self.project(p).arc_length_m
    }

    /// Projection onto the vertices `first..=last` (segments between them).
    fn project_in(&self, p: Vector2<f64>, first: usize, last: usize) -> CentrelineProjection {
        let mut best: Option<(f64, usize, f64)> = None;
        let last = last.max(first + 1).min(self.points.len() - 1);
        let first = first.min(last - 1);
        for i in first..last {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let d = b - a;
            let len2 = d.norm_squared();
            let t = if len2 > 0.0 {
                ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let dist2 = (a + d * t - p).norm_squared();
            if best.is_none_or(|(b2, _, _)| dist2 < b2) {
                best = Some((dist2, i, t));
            }
        }
        let (dist2, i, t) = best.unwrap_or((0.0, 0, 0.0));
        let (a, b) = (self.points[i], self.points[i + 1]);
        let d = b - a;
        let len = d.norm();
        let dir = if len > 0.0 { d / len } else { Vector2::x() };
        let closest = a + d * t;
        let rel = p - a;
        CentrelineProjection {
            arc_length_m: self.arc_m[i] + len * t,
            lateral_m: dir.x * rel.y - dir.y * rel.x,
            distance_m: dist2.sqrt(),
            closest_m: closest,
            heading_rad: dir.y.atan2(dir.x),
        }
    }
}

/// A built road: its centre line, its width and the objects that make it in a world.
#[derive(Clone, Debug, PartialEq)]
pub struct RoadWorld {
    /// The centre line, for metrics and for synthesising masks.
    pub centreline: Centreline,
    /// Road width, m.
    pub width_m: f64,
    /// Height of the road's top face above the ground (z = 0), m.
    pub surface_height_m: f64,
    /// The ground (first) and the road pieces, ready for [`SimWorld::add_object`].
    pub objects: Vec<StaticObject>,
}

impl RoadWorld {
    /// Builds the centre line and the objects of `spec`.
    ///
    /// Errors on a spec that cannot make a road (non-positive width or length, fewer than
    /// two distinct points).
    pub fn build(spec: &RoadSpec) -> Result<Self, SimError> {
        let bad = |what: &str| SimError::Shape(format!("road spec: {what}"));
        if !(spec.width_m.is_finite() && spec.width_m > 0.0) {
            return Err(bad("width_m must be positive"));
        }
        if !(spec.thickness_m.is_finite() && spec.thickness_m > 0.003) {
            return Err(bad("thickness_m must exceed 3 mm"));
        }
        let centreline = if spec.points_m.is_empty() {
            if !(spec.length_m.is_finite() && spec.length_m > 0.0) {
                return Err(bad("length_m must be positive"));
            }
            Centreline::new(parametric_centreline(spec))
        } else {
            Centreline::new(spec.points_m.iter().map(|p| Vector2::new(p[0], p[1])))
        }
        .ok_or_else(|| bad("the centre line needs two distinct finite points"))?;
        let objects = road_objects(spec, &centreline);
        Ok(Self {
            centreline,
            width_m: spec.width_m,
            surface_height_m: spec.thickness_m + 0.001,
            objects,
        })
    }

    /// Adds the ground and the road to `world`; returns their colliders in object order.
    pub fn add_to(&self, world: &mut SimWorld) -> Result<Vec<ColliderHandle>, SimError> {
        self.objects.iter().map(|o| world.add_object(o)).collect()
    }

    /// Whether `p` (world x, y, m) is on the road surface (within half the width of the
    /// centre line, between its ends).
    pub fn on_road(&self, p: Vector2<f64>) -> bool {
        self.centreline.project(p).distance_m <= 0.5 * self.width_m
    }

    /// Whether a road object's top face covers `p`: what a nadir camera would see as road.
    /// Used to check that the pieces leave no gaps.
    pub fn surface_covers(&self, p: Vector2<f64>) -> bool {
        self.objects
            .iter()
            .filter(|o| o.class == SemanticClass::Road)
            .any(|o| footprint_contains(o, p))
    }
}

/// Whether the top view of a road box or disc contains `p`.
fn footprint_contains(object: &StaticObject, p: Vector2<f64>) -> bool {
    let local = object
        .world_from_object
        .inverse_transform_point(&nalgebra::Point3::new(p.x, p.y, 0.0));
    match object.shape {
        ShapeSpec::Box { half_extents_m: h } => local.x.abs() <= h[0] && local.y.abs() <= h[1],
        ShapeSpec::Cylinder { radius_m, .. } => local.x.hypot(local.y) <= radius_m,
        _ => false,
    }
}

/// SplitMix64: a tiny seeded generator, so the sim crate needs no RNG dependency.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The seeded parametric centre line: lead-in straight, then `num_curves` equal slots each
/// holding one raised-cosine curvature bump followed by a straight remainder.
fn parametric_centreline(spec: &RoadSpec) -> Vec<Vector2<f64>> {
    let mut rng = SplitMix64(spec.seed ^ 0x005E_ED0F_40AD);
    let length = spec.length_m;
    let lead_in = spec.lead_in_m.clamp(0.0, length);
    let n = spec.num_curves;
    let slot = if n > 0 {
        (length - lead_in) / n as f64
    } else {
        0.0
    };
    let max_curvature = if spec.min_radius_m > 0.0 {
        1.0 / spec.min_radius_m
    } else {
        f64::INFINITY
    };
    // (start, length, peak curvature) of each curve.
    let mut curves = Vec::with_capacity(n);
    for k in 0..n {
        let [lo, hi] = spec.heading_change_deg;
        let change = (lo + (hi - lo) * rng.uniform()).to_radians();
        let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        let curve_len = slot * (0.7 + 0.3 * rng.uniform());
        // A raised-cosine bump of peak kappa over curve_len turns by kappa * curve_len / 2.
        let mut peak = if curve_len > 0.0 {
            2.0 * change / curve_len
        } else {
            0.0
        };
        peak = peak.min(max_curvature);
        curves.push((lead_in + k as f64 * slot, curve_len, sign * peak));
    }
    let curvature = |s: f64| -> f64 {
        curves
            .iter()
            .filter(|(start, len, _)| s >= *start && s < start + len && *len > 0.0)
            .map(|(start, len, peak)| {
                let phase = (s - start) / len;
                peak * 0.5 * (1.0 - (2.0 * std::f64::consts::PI * phase).cos())
            })
            .sum()
    };
    let ds = spec.sample_spacing_m.clamp(0.05, 5.0);
    let steps = (length / ds).ceil().max(1.0) as usize;
    let ds = length / steps as f64;
    let mut heading = spec.start_heading_deg.to_radians();
    let mut p = Vector2::new(spec.origin_m[0], spec.origin_m[1]);
    let mut points = Vec::with_capacity(steps + 1);
    points.push(p);
    // Midpoint rule on heading: second-order accurate and deterministic.
    for i in 0..steps {
        let s = i as f64 * ds;
        let k_mid = curvature(s + 0.5 * ds);
        let mid_heading = heading + 0.5 * ds * k_mid;
        p += Vector2::new(mid_heading.cos(), mid_heading.sin()) * ds;
        heading += ds * k_mid;
        points.push(p);
    }
    points
}

/// Ground plus road boxes along chords of one dash period plus joint discs.
fn road_objects(spec: &RoadSpec, centreline: &Centreline) -> Vec<StaticObject> {
    let half_width = 0.5 * spec.width_m;
    let road_look = Appearance {
        color: spec.road_color,
        secondary_color: spec.paint_color,
        texture: spec.surface_texture,
        texture_scale_m: spec.marking_offset_m.max(0.05) as f32,
        specular: 0.1,
    };
    let grass_look = Appearance {
        color: spec.grass_colors[0],
        secondary_color: spec.grass_colors[1],
        texture: spec.terrain_texture,
        texture_scale_m: spec.grass_scale_m.max(0.05) as f32,
        specular: 0.0,
    };
    let mut objects = Vec::new();
    // Ground: a box whose top face is z = 0 around the road's bounding box.
    let (mut lo, mut hi) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    for p in centreline.points() {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let margin = spec.ground_margin_m.max(0.0) + half_width;
    let (lo, hi) = (lo.add_scalar(-margin), hi.add_scalar(margin));
    let centre = 0.5 * (lo + hi);
    let ground_half_thickness = 0.05;
    objects.push(StaticObject {
        name: "ground".into(),
        shape: ShapeSpec::Box {
            half_extents_m: [
                0.5 * (hi.x - lo.x),
                0.5 * (hi.y - lo.y),
                ground_half_thickness,
            ],
        },
        mesh: None,
        world_from_object: Isometry3::translation(centre.x, centre.y, -ground_half_thickness),
        appearance: grass_look,
        class: SemanticClass::Terrain,
        friction: spec.friction,
        motion: None,
    });
    // Chords of one dash period so the dashes continue from box to box.
    let period = 2.0 * spec.marking_offset_m.max(0.05);
    let length = centreline.length_m();
    let pieces = (length / period).ceil().max(1.0) as usize;
    let mut joints = Vec::with_capacity(pieces + 1);
    for k in 0..=pieces {
        let s = (k as f64 * period).min(length);
        joints.push(centreline.point_at(s));
    }
    joints.dedup_by(|a, b| (*a - *b).norm() < 1e-6);
    let thickness = spec.thickness_m;
    let pose = |xy: Vector2<f64>, yaw: f64, z: f64| {
        Isometry3::from_parts(
            Translation3::new(xy.x, xy.y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    };
    for (i, w) in joints.windows(2).enumerate() {
        let d = w[1] - w[0];
        let yaw = d.y.atan2(d.x);
        let top = thickness + if i % 2 == 1 { 0.001 } else { 0.0 };
        objects.push(StaticObject {
            name: format!("road/segment{i:03}"),
            shape: ShapeSpec::Box {
                half_extents_m: [0.5 * d.norm(), half_width, 0.5 * top],
            },
            mesh: None,
            world_from_object: pose(0.5 * (w[0] + w[1]), yaw, 0.5 * top),
            appearance: road_look,
            class: SemanticClass::Road,
            friction: spec.friction,
            motion: None,
        });
    }
    // Joint discs, 1 mm below the boxes, oriented along the bisector of their two chords.
    let disc_top = thickness - 0.001;
    for i in 1..joints.len().saturating_sub(1) {
        let (a, b) = (joints[i] - joints[i - 1], joints[i + 1] - joints[i]);
        let bisector = a.normalize() + b.normalize();
        let yaw = bisector.y.atan2(bisector.x);
        objects.push(StaticObject {
            name: format!("road/joint{i:03}"),
            shape: ShapeSpec::Cylinder {
                radius_m: half_width,
                half_height_m: 0.5 * disc_top,
            },
            mesh: None,
            world_from_object: pose(joints[i], yaw, 0.5 * disc_top),
            appearance: road_look,
            class: SemanticClass::Road,
            friction: spec.friction,
            motion: None,
        });
    }
    objects
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_centreline_projection() {
        let c =
            Centreline::new([Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0)]).expect("two points");
        let p = c.project(Vector2::new(3.0, 1.5));
        assert!((p.arc_length_m - 3.0).abs() < 1e-12);
        assert!((p.lateral_m - 1.5).abs() < 1e-12);
        let right = c.project(Vector2::new(3.0, -2.0));
        assert!((right.lateral_m + 2.0).abs() < 1e-12 && (right.distance_m - 2.0).abs() < 1e-12);
        assert!(Centreline::new([Vector2::new(1.0, 1.0), Vector2::new(1.0, 1.0)]).is_none());
    }
}
