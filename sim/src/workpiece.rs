//! The peg-in-hole workpiece (`peg-in-hole-segmentation.txt`, Fig. 1-2): a flat plate with
//! five blind holes, as a fixed body whose collider is a compound of convex pieces.
//!
//! Why convex pieces: on rapier 0.36 a hole as a triangle mesh exploded or let the peg tunnel
//! except at 1/1000 s, while ~48 convex sectors per hole plus a bottom worked at 1/240 to
//! 1/1000 s with 0.25-0.5 mm clearance (measured).
//!
//! Decomposition: every hole sits in a square cell of side [`WorkpieceSpec::cell_m`]. The
//! cell's material around the hole is cut into [`WorkpieceSpec::sectors`] angular sectors
//! (a multiple of 8, so the cell's corners fall on sector boundaries); each sector is the
//! convex hull of its inner chord (at radius `r / cos(pi / N)`, so the polygonal hole
//! circumscribes the true circle and the clearance is never below the spec), the optional
//! 45-degree chamfer at the entry, and the stretch of the cell's edge it faces. A cuboid
//! under each hole is its bottom. The plate outside the cells is covered by cuboids on the
//! grid of all cell edges, merged along x.
//!
//! Frames: the plate frame has its origin at the centre of the top face, +z the top face's
//! outward normal, x along the plate's length; the plate fills `[-L/2, L/2] x [-W/2, W/2] x
//! [-t, 0]`. A hole frame has its origin at the centre of the hole's entry (on the top face,
//! where the chamfer begins), +z out of the part along the hole axis, x and y along the
//! plate's. This is the convention of [`roboloop_control::arm::HoleEstimate`].
//!
//! It also exposes the ground truth the metrics need (the true hole frames) and the "CAD
//! model" registration aligns with ([`WorkpieceSpec::sample_surface`]).

use nalgebra::{Isometry3, Point3, Translation3, Unit, Vector3};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, RigidBodyBuilder, RigidBodyHandle, SharedShape,
};
use roboloop_control::arm::HoleEstimate;
use serde::{Deserialize, Serialize};

use crate::appearance::{Appearance, SemanticClass, TextureKind};
use crate::convert::{to_pose, to_vec3};
use crate::error::SimError;
use crate::world::SimWorld;

/// A plate with holes, as a scenario describes it. Lengths in metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkpieceSpec {
    /// Unique name of the body.
    pub name: String,
    /// Position of the plate frame (top-face centre), world frame, metres.
    pub position_m: [f64; 3],
    /// Heading of the plate about world +z, radians.
    pub yaw_rad: f64,
    /// Length (x) and width (y) of the plate, metres.
    pub size_m: [f64; 2],
    /// Thickness, metres.
    pub thickness_m: f64,
    /// Hole centres in the plate frame (x, y), metres. The paper's part has five.
    pub holes_m: Vec<[f64; 2]>,
    /// Radius of the peg the holes are made for, metres.
    pub peg_radius_m: f64,
    /// Radial clearance: hole radius minus peg radius, metres (0.5 mm: the diametral
    /// clearance is 1 mm, the paper's "below 1 mm" bound).
    pub radial_clearance_m: f64,
    /// Width (= depth, 45 degrees) of the chamfer at each hole's entry, metres (0: none).
    pub chamfer_m: f64,
    /// Depth of each hole below the top face, metres (less than the thickness: blind).
    pub hole_depth_m: f64,
    /// Side of the square cell around each hole, metres.
    pub cell_m: f64,
    /// Convex sectors per hole (a multiple of 8).
    pub sectors: usize,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// How it looks (dark carbon fibre by default).
    pub appearance: Appearance,
}

impl Default for WorkpieceSpec {
    fn default() -> Self {
        Self {
            name: "workpiece".into(),
            position_m: [0.5, 0.0, 0.03],
            yaw_rad: 0.0,
            size_m: [0.30, 0.20],
            thickness_m: 0.03,
            // Five holes, no symmetry (so registration has a unique answer).
            holes_m: vec![
                [-0.10, 0.05],
                [-0.04, -0.05],
                [0.02, 0.04],
                [0.08, -0.03],
                [0.11, 0.06],
            ],
            peg_radius_m: 0.005,
            radial_clearance_m: 0.0005,
            chamfer_m: 0.0005,
            hole_depth_m: 0.025,
            cell_m: 0.04,
            sectors: 48,
            friction: 0.2,
            appearance: Appearance {
                color: [0.03, 0.03, 0.035],
                secondary_color: [0.09, 0.09, 0.1],
                texture: TextureKind::CarbonFibre,
                texture_scale_m: 0.004,
                specular: 0.6,
            },
        }
    }
}

/// Points and outward unit normals sampled on a surface, in the plate frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceSamples {
    /// Positions, metres.
    pub points: Vec<Point3<f64>>,
    /// Outward unit normals, one per point.
    pub normals: Vec<Vector3<f64>>,
}

/// A placed workpiece: its body, collider and geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Workpiece {
    /// What it was built from.
    pub spec: WorkpieceSpec,
    /// The fixed body (its frame is the plate frame).
    pub body: RigidBodyHandle,
    /// The compound collider.
    pub collider: ColliderHandle,
}

impl WorkpieceSpec {
    /// `world_from_plate`.
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::new(Vector3::from(self.position_m), Vector3::z() * self.yaw_rad)
    }

    /// Hole radius (peg radius plus radial clearance), metres.
    pub fn hole_radius_m(&self) -> f64 {
        self.peg_radius_m + self.radial_clearance_m
    }

    /// `plate_from_hole` of every hole.
    pub fn hole_frames_plate(&self) -> Vec<Isometry3<f64>> {
        self.holes_m
            .iter()
            .map(|h| Isometry3::translation(h[0], h[1], 0.0))
            .collect()
    }

    /// `world_from_hole` of every hole (the ground truth).
    pub fn hole_frames_world(&self) -> Vec<Isometry3<f64>> {
        let world_from_plate = self.pose();
        self.hole_frames_plate()
            .iter()
            .map(|h| world_from_plate * h)
            .collect()
    }

    /// The true holes as [`HoleEstimate`]s in the frame `frame_from_world` maps into (pass
    /// `base_from_world` for the arm's base frame).
    pub fn holes_in(&self, frame_from_world: &Isometry3<f64>) -> Vec<HoleEstimate> {
        self.hole_frames_world()
            .iter()
            .map(|h| {
                let f = frame_from_world * h;
                HoleEstimate {
                    position_m: f.translation.vector,
                    normal: Unit::new_normalize(f.rotation * Vector3::z()),
                }
            })
            .collect()
    }

    /// Checks the geometry: positive sizes, clearance, a blind hole shallower than the plate,
    /// sectors a multiple of 8, cells inside the plate and not overlapping, hole plus chamfer
    /// inside its cell.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |m: String| Err(SimError::Shape(format!("workpiece '{}': {m}", self.name)));
        let positive = [
            self.size_m[0],
            self.size_m[1],
            self.thickness_m,
            self.peg_radius_m,
            self.hole_depth_m,
            self.cell_m,
        ];
        if positive.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return bad("sizes, radius, depth and cell must be positive".into());
        }
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !non_negative(self.radial_clearance_m) || !non_negative(self.chamfer_m) {
            return bad("clearance and chamfer must be non-negative".into());
        }
        if self.hole_depth_m >= self.thickness_m {
            return bad("holes must be shallower than the plate (blind holes)".into());
        }
        if self.chamfer_m >= self.hole_depth_m {
            return bad("the chamfer must be shallower than the hole".into());
        }
        if self.sectors < 8 || !self.sectors.is_multiple_of(8) {
            return bad(format!("sectors = {} is not a multiple of 8", self.sectors));
        }
        let outer = (self.hole_radius_m() + self.chamfer_m)
            / (std::f64::consts::PI / self.sectors as f64).cos();
        if outer >= 0.45 * self.cell_m {
            return bad("hole and chamfer do not fit in the cell".into());
        }
        let half_cell = 0.5 * self.cell_m;
        for (i, h) in self.holes_m.iter().enumerate() {
            if h[0].abs() + half_cell > 0.5 * self.size_m[0] + 1e-12
                || h[1].abs() + half_cell > 0.5 * self.size_m[1] + 1e-12
            {
                return bad(format!("hole {i}'s cell sticks out of the plate"));
            }
            for (j, g) in self.holes_m.iter().enumerate().skip(i + 1) {
                if (h[0] - g[0]).abs() < self.cell_m - 1e-12
                    && (h[1] - g[1]).abs() < self.cell_m - 1e-12
                {
                    return bad(format!("the cells of holes {i} and {j} overlap"));
                }
            }
        }
        Ok(())
    }

    /// The convex pieces of the plate: `(plate_from_piece, shape)`.
    pub fn pieces(&self) -> Result<Vec<(Isometry3<f64>, SharedShape)>, SimError> {
        self.validate()?;
        let mut pieces = Vec::new();
        let n = self.sectors;
        let cos_half = (std::f64::consts::PI / n as f64).cos();
        let r_in = self.hole_radius_m() / cos_half;
        let r_top = (self.hole_radius_m() + self.chamfer_m) / cos_half;
        let half_cell = 0.5 * self.cell_m;
        let depth = self.hole_depth_m;
        let ch = self.chamfer_m;
        for h in &self.holes_m {
            let centre = Isometry3::translation(h[0], h[1], 0.0);
            for k in 0..n {
                let mut points = Vec::with_capacity(10);
                for a in [k, k + 1] {
                    let theta = std::f64::consts::TAU * a as f64 / n as f64;
                    let (s, c) = theta.sin_cos();
                    let outer = half_cell / c.abs().max(s.abs());
                    points.push(Vector3::new(r_top * c, r_top * s, 0.0));
                    if ch > 0.0 {
                        points.push(Vector3::new(r_in * c, r_in * s, -ch));
                    }
                    points.push(Vector3::new(r_in * c, r_in * s, -depth));
                    points.push(Vector3::new(outer * c, outer * s, 0.0));
                    points.push(Vector3::new(outer * c, outer * s, -depth));
                }
                let pts: Vec<_> = points.iter().map(to_vec3).collect();
                let shape = SharedShape::convex_hull(&pts)
                    .ok_or_else(|| SimError::Shape(format!("degenerate hole sector {k}")))?;
                pieces.push((centre, shape));
            }
            // The bottom, under the hole.
            let bottom_half = 0.5 * (self.thickness_m - depth);
            pieces.push((
                centre * Translation3::new(0.0, 0.0, -depth - bottom_half),
                SharedShape::cuboid(half_cell as f32, half_cell as f32, bottom_half as f32),
            ));
        }
        // The rest of the plate: the grid of all cell edges, cells left out, merged along x.
        let (hx, hy) = (0.5 * self.size_m[0], 0.5 * self.size_m[1]);
        let mut xs = vec![-hx, hx];
        let mut ys = vec![-hy, hy];
        for h in &self.holes_m {
            xs.extend([h[0] - half_cell, h[0] + half_cell]);
            ys.extend([h[1] - half_cell, h[1] + half_cell]);
        }
        let dedup = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        };
        dedup(&mut xs);
        dedup(&mut ys);
        let in_cell = |x: f64, y: f64| {
            self.holes_m
                .iter()
                .any(|h| (x - h[0]).abs() < half_cell && (y - h[1]).abs() < half_cell)
        };
        let half_t = 0.5 * self.thickness_m;
        for row in ys.windows(2) {
            let ym = 0.5 * (row[0] + row[1]);
            let mut run: Option<f64> = None;
            for (i, col) in xs.windows(2).enumerate() {
                let xm = 0.5 * (col[0] + col[1]);
                let filled = !in_cell(xm, ym);
                if filled && run.is_none() {
                    run = Some(col[0]);
                }
                let last = i + 2 == xs.len();
                if let Some(x0) = run
                    && (!filled || last)
                {
                    let x1 = if filled { col[1] } else { col[0] };
                    pieces.push((
                        Isometry3::translation(0.5 * (x0 + x1), ym, -half_t),
                        SharedShape::cuboid(
                            (0.5 * (x1 - x0)) as f32,
                            (0.5 * (row[1] - row[0])) as f32,
                            half_t as f32,
                        ),
                    ));
                    run = None;
                }
            }
        }
        Ok(pieces)
    }

    /// The compound collider shape of the plate, in the plate frame.
    pub fn shape(&self) -> Result<SharedShape, SimError> {
        let pieces = self
            .pieces()?
            .into_iter()
            .map(|(pose, shape)| (to_pose(&pose), shape))
            .collect();
        Ok(SharedShape::compound(pieces))
    }

    /// Places the workpiece as a fixed body tagged [`SemanticClass::Workpiece`].
    pub fn spawn(&self, world: &mut SimWorld) -> Result<Workpiece, SimError> {
        let shape = self.shape()?;
        let body = world
            .physics
            .insert_body(RigidBodyBuilder::fixed().pose(to_pose(&self.pose())));
        let collider = world.insert_tagged(
            ColliderBuilder::new(shape).friction(self.friction as f32),
            body,
            self.name.clone(),
            SemanticClass::Workpiece,
            self.appearance,
            None,
        );
        Ok(Workpiece {
            spec: self.clone(),
            body,
            collider,
        })
    }

    /// A "CAD model" point sampling of the surface a camera can see, in the plate frame:
    /// the top face (holes cut out) on a grid of `spacing_m`, the four side faces, the
    /// chamfers and, with `hole_interiors`, the hole walls and bottoms. The underside is
    /// left out. Deterministic (no randomness).
    pub fn sample_surface(&self, spacing_m: f64, hole_interiors: bool) -> SurfaceSamples {
        let mut out = SurfaceSamples::default();
        let step = spacing_m.max(1e-4);
        let (hx, hy, t) = (0.5 * self.size_m[0], 0.5 * self.size_m[1], self.thickness_m);
        let r = self.hole_radius_m();
        let r_top = r + self.chamfer_m;
        let mut push = |p: Point3<f64>, n: Vector3<f64>| {
            out.points.push(p);
            out.normals.push(n);
        };
        let grid = |from: f64, to: f64| {
            let count = ((to - from) / step).floor().max(0.0) as usize;
            let offset = 0.5 * ((to - from) - count as f64 * step);
            (0..=count).map(move |i| from + offset + i as f64 * step)
        };
        // Top face.
        for y in grid(-hy, hy) {
            for x in grid(-hx, hx) {
                let outside = self
                    .holes_m
                    .iter()
                    .all(|h| (x - h[0]).hypot(y - h[1]) > r_top);
                if outside {
                    push(Point3::new(x, y, 0.0), Vector3::z());
                }
            }
        }
        // Sides.
        for z in grid(-t, 0.0) {
            for x in grid(-hx, hx) {
                push(Point3::new(x, -hy, z), -Vector3::y());
                push(Point3::new(x, hy, z), Vector3::y());
            }
            for y in grid(-hy, hy) {
                push(Point3::new(-hx, y, z), -Vector3::x());
                push(Point3::new(hx, y, z), Vector3::x());
            }
        }
        // Hole surfaces: normals point into the hole (out of the material).
        for h in &self.holes_m {
            let around =
                |radius: f64| ((std::f64::consts::TAU * radius / step).ceil() as usize).max(8);
            if self.chamfer_m > 0.0 {
                let mid = 0.5 * (r + r_top);
                let m = around(mid);
                for i in 0..m {
                    let a = std::f64::consts::TAU * i as f64 / m as f64;
                    let (s, c) = a.sin_cos();
                    let n = Vector3::new(-c, -s, 1.0).normalize();
                    push(
                        Point3::new(h[0] + mid * c, h[1] + mid * s, -0.5 * self.chamfer_m),
                        n,
                    );
                }
            }
            if hole_interiors {
                let m = around(r);
                for z in grid(-self.hole_depth_m, -self.chamfer_m) {
                    for i in 0..m {
                        let a = std::f64::consts::TAU * i as f64 / m as f64;
                        let (s, c) = a.sin_cos();
                        push(
                            Point3::new(h[0] + r * c, h[1] + r * s, z),
                            Vector3::new(-c, -s, 0.0),
                        );
                    }
                }
                for y in grid(-r, r) {
                    for x in grid(-r, r) {
                        if x.hypot(y) < r {
                            push(
                                Point3::new(h[0] + x, h[1] + y, -self.hole_depth_m),
                                Vector3::z(),
                            );
                        }
                    }
                }
            }
        }
        out
    }
}

impl Workpiece {
    /// `world_from_hole` of every hole (ground truth).
    pub fn hole_frames_world(&self) -> Vec<Isometry3<f64>> {
        self.spec.hole_frames_world()
    }
}
