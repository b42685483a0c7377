//! RENA, the Ray-based Eight Neighborhood Algorithm of edrsnet-uav-road-following.txt
//! (Section III-E, Fig. 7): road boundaries and a target point from a binary road mask.
//!
//! # Algorithm
//! 1. **Rays.** From the middle of the bottom edge, four rays at -60, -30, +30 and +60
//!    degrees from straight up (negative: to the left). Walking out along each, the first
//!    white-to-black transition (road to background) is a boundary point, the seed of one
//!    trace. A black run shorter than `min_gap_px` is a hole or speck and is stepped over.
//!    If the bottom-middle pixel is not road, the origin moves to the middle of the road
//!    run closest to the centre in the lowest row (within `origin_search_fraction` of the
//!    height) that has one.
//! 2. **Direction-constrained eight-neighbourhood search.** From each seed the boundary is
//!    followed through the 8-neighbourhood: the neighbours are swept, starting on the road
//!    side, counter-clockwise (on screen) for the left boundary going up and clockwise for
//!    the right boundary going up (the reverse senses going down), and the search stops at
//!    the next white-to-black transition of the sweep: that white pixel is the next
//!    boundary point and the start of the next sweep. This is the paper's O(boundary)
//!    search instead of a breadth-first search over the whole road. A trace stops at the
//!    image border (the road leaves the image), at a pixel already traced, when it has
//!    turned back more than `max_backtrack_fraction` of the image height, or after
//!    `4 (W + H)` steps. A seed whose traces never reach the border (and are shorter than
//!    half the image height) followed the rim of a hole or of an isolated blob and is
//!    dropped; the ray then goes on to its next transition.
//! 3. **Sides and outliers.** Each traced pixel is a left boundary point if its left
//!    neighbour is background and a right one if its right neighbour is; the points of a
//!    row are reduced to their median. Rows a trace did not reach (it stopped early in a
//!    noisy mask) are filled by scanning the row outwards from the centre estimate of the
//!    row below, stepping over background runs shorter than `min_gap_px` (our addition,
//!    not the paper's; it stops where the road ends or forks). Each side is fitted with
//!    `x = poly(y)` (degree `fit_degree`, least squares) with iterative outlier rejection
//!    (residuals above `max(outlier_px, outlier_mad * 1.4826 * MAD)` are dropped, up to
//!    four rounds).
//! 4. **Agreement.** When both sides fit, their width must stay positive and consistent
//!    (within `width_tolerance` of its median) over the rows they share; otherwise, as in
//!    the paper, the side with more points wins and the centre line is that boundary offset
//!    by half the road width (the last consistent width this extractor saw, or
//!    `fallback_width_fraction` of the image width).
//! 5. **Target.** The centre line at the row `target_row_fraction` of the height from the
//!    top (clamped to the rows the boundaries cover) is the target point; its direction
//!    there is the heading.
//!
//! # Conventions
//! Pixel coordinates are continuous, OpenCV-style: x right, y down, pixel (i, j) covers
//! `[i, i + 1) x [j, j + 1)` with its centre at `(i + 0.5, j + 0.5)`; boundaries are pixel
//! edges (a left boundary at the left edge of the first road pixel). The heading is the
//! centre line's direction relative to image-up, positive towards image-left
//! (counter-clockwise on screen): for a nadir camera whose image top is the body's forward
//! axis, it is the road's heading relative to the vehicle's, in the world's
//! counter-clockwise convention. The target pixel feeds
//! `roboloop_control::px4::ground_from_nadir_pixel` directly (its image centre is
//! `image_size / 2` in the same continuous coordinates).

use nalgebra::{DMatrix, DVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::mask::Mask;

/// RENA's tunables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenaParams {
    /// Ray angles from straight up, degrees; each is cast to both sides ([30, 60]).
    pub ray_angles_deg: Vec<f64>,
    /// Background runs along a ray shorter than this are holes, not the boundary, px (3).
    pub min_gap_px: u32,
    /// Target row as a fraction of the image height from the top (0.25).
    pub target_row_fraction: f64,
    /// Polynomial degree of the boundary fits `x = poly(y)` (2).
    pub fit_degree: usize,
    /// Smallest residual treated as an outlier, px (2.0).
    pub outlier_px: f64,
    /// Residual threshold in robust standard deviations (1.4826 MAD) (3.0).
    pub outlier_mad: f64,
    /// Fewest rows a boundary side needs to count (8).
    pub min_boundary_rows: usize,
    /// Largest relative spread of the road width between the two sides before they
    /// "disagree" (0.5).
    pub width_tolerance: f64,
    /// Road width assumed when only one side is usable and no width has been measured yet,
    /// as a fraction of the image width (0.3).
    pub fallback_width_fraction: f64,
    /// How far a trace may turn back against its direction, fraction of the height (0.15).
    pub max_backtrack_fraction: f64,
    /// When the bottom-middle pixel is not road, how far up (fraction of the height) to
    /// look for a road run to start the rays from (0.5: with a nadir camera the vehicle is
    /// at the image centre, so this still finds a road that begins under the vehicle).
    pub origin_search_fraction: f64,
}

impl Default for RenaParams {
    fn default() -> Self {
        Self {
            ray_angles_deg: vec![30.0, 60.0],
            min_gap_px: 3,
            target_row_fraction: 0.25,
            fit_degree: 2,
            outlier_px: 2.0,
            outlier_mad: 3.0,
            min_boundary_rows: 8,
            width_tolerance: 0.5,
            fallback_width_fraction: 0.3,
            max_backtrack_fraction: 0.15,
            origin_search_fraction: 0.5,
        }
    }
}

/// A fitted road boundary: `x = c0 + c1 t + c2 t^2 + ...` with `t = (y - y_ref) / y_scale`.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundaryFit {
    /// Polynomial coefficients in `t`, lowest order first.
    pub coefficients: Vec<f64>,
    /// Reference row of `t`, px.
    pub y_ref: f64,
    /// Scale of `t`, px.
    pub y_scale: f64,
    /// Rows covered by the inliers, `(top, bottom)`, px (continuous, row centres).
    pub y_range: (f64, f64),
    /// Rows kept as inliers.
    pub inliers: usize,
    /// Rows rejected as outliers.
    pub outliers: usize,
    /// RMS residual of the inliers, px.
    pub rms_px: f64,
}

impl BoundaryFit {
    /// The boundary's x at row `y`, px.
    pub fn x_at(&self, y: f64) -> f64 {
        let t = (y - self.y_ref) / self.y_scale;
        self.coefficients
            .iter()
            .rev()
            .fold(0.0, |acc, c| acc * t + c)
    }

    /// `dx/dy` at row `y`.
    pub fn slope_at(&self, y: f64) -> f64 {
        let t = (y - self.y_ref) / self.y_scale;
        let mut d = 0.0;
        for (k, c) in self.coefficients.iter().enumerate().skip(1).rev() {
            d = d * t + k as f64 * c;
        }
        d / self.y_scale
    }
}

/// Which boundaries the centre line came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CentreSource {
    /// The mean of both boundaries.
    Both,
    /// The left boundary offset by half the road width.
    LeftOnly,
    /// The right boundary offset by half the road width.
    RightOnly,
}

/// What RENA found when it found a road.
#[derive(Clone, Debug, PartialEq)]
pub struct RoadEstimate {
    /// The target point on the centre line, continuous pixel coordinates (x right, y down).
    pub target_px: Vector2<f64>,
    /// Centre-line direction at the target relative to image-up, rad, positive to the left.
    pub heading_rad: f64,
    /// Centre line minus the image's middle column at the middle row, px (positive: the
    /// road centre is right of the image centre).
    pub centre_offset_px: f64,
    /// Road width at the target row, px.
    pub width_px: f64,
    /// How the centre line was made.
    pub source: CentreSource,
    /// The left boundary fit, if that side was usable.
    pub left: Option<BoundaryFit>,
    /// The right boundary fit, if that side was usable.
    pub right: Option<BoundaryFit>,
    /// Every traced boundary pixel (x, y) of both sides, for drawing Fig. 7 (c).
    pub boundary_pixels: Vec<(u32, u32)>,
    /// The ray origin actually used, pixel (x, y).
    pub origin: (u32, u32),
    /// Whether the target pixel is road in the mask.
    pub target_on_road: bool,
}

impl RoadEstimate {
    /// The centre line's x at row `y`, px.
    pub fn centre_x_at(&self, y: f64) -> f64 {
        match (self.source, &self.left, &self.right) {
            (CentreSource::Both, Some(l), Some(r)) => 0.5 * (l.x_at(y) + r.x_at(y)),
            (CentreSource::LeftOnly, Some(l), _) => l.x_at(y) + 0.5 * self.width_px,
            (CentreSource::RightOnly, _, Some(r)) => r.x_at(y) - 0.5 * self.width_px,
            _ => self.target_px.x,
        }
    }
}

/// Why RENA found no road.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoRoad {
    /// The mask's buffer does not match its size, or the mask is smaller than 3x3.
    InvalidMask,
    /// No road pixels near the bottom of the image to cast the rays from.
    NoRoadAtBottom,
    /// Rays and traces found too few boundary points on either side.
    NoBoundary,
}

/// RENA's answer for one mask.
#[derive(Clone, Debug, PartialEq)]
pub enum RenaResult {
    /// A road, its boundaries and the target point (boxed: it is large, "no road" is not).
    Road(Box<RoadEstimate>),
    /// No usable road in this mask; the caller should hold (or keep its last target).
    NoRoad(NoRoad),
}

impl RenaResult {
    /// The estimate, if a road was found.
    pub fn road(&self) -> Option<&RoadEstimate> {
        match self {
            RenaResult::Road(r) => Some(r.as_ref()),
            RenaResult::NoRoad(_) => None,
        }
    }
}

/// Neighbour offsets, index increasing counter-clockwise on screen (y down):
/// E, NE, N, NW, W, SW, S, SE.
const DIRS: [(i32, i32); 8] = [
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];
const NORTH: usize = 2;
const SOUTH: usize = 6;

/// Sweep sense of a trace.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sense {
    /// Counter-clockwise on screen (left boundary going up, right boundary going down).
    Ccw,
    /// Clockwise on screen (right boundary going up, left boundary going down).
    Cw,
}

/// A RENA extractor: parameters, scratch buffers and the last consistent road width.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Rena {
    /// The tunables.
    pub params: RenaParams,
    visited: Vec<u32>,
    stamp: u32,
    width_memory_px: Option<f64>,
}

/// A trace's outcome.
struct Trace {
    touched_border: bool,
}

impl Rena {
    /// An extractor with the given parameters.
    pub fn new(params: RenaParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// Forgets the remembered road width.
    pub fn reset(&mut self) {
        self.width_memory_px = None;
    }

    /// The road width last measured with both boundaries in agreement, px.
    pub fn remembered_width_px(&self) -> Option<f64> {
        self.width_memory_px
    }

    /// Runs RENA on one mask (any non-zero byte is road). Never panics.
    pub fn extract(&mut self, mask: &Mask) -> RenaResult {
        if mask.check_size().is_err() || mask.width < 3 || mask.height < 3 {
            return RenaResult::NoRoad(NoRoad::InvalidMask);
        }
        let h = mask.height as i32;
        let Some(origin) = find_origin(mask, self.params.origin_search_fraction) else {
            return RenaResult::NoRoad(NoRoad::NoRoadAtBottom);
        };
        self.begin(mask);
        let mut traced: Vec<(u32, u32)> = Vec::new();
        let mut angles: Vec<f64> = Vec::new();
        for a in &self.params.ray_angles_deg {
            if a.is_finite() {
                angles.push(-a.abs());
                angles.push(a.abs());
            }
        }
        let backtrack = (self.params.max_backtrack_fraction.clamp(0.0, 1.0) * h as f64) as i32;
        for angle in angles {
            let transitions =
                ray_transitions(mask, origin, angle.to_radians(), self.params.min_gap_px);
            for seed in transitions {
                let mark = traced.len();
                let left_side = angle < 0.0;
                let (up, down) = if left_side {
                    (Sense::Ccw, Sense::Cw)
                } else {
                    (Sense::Cw, Sense::Ccw)
                };
                if self.is_visited(mask, seed) {
                    // Already on a traced boundary: this ray's job is done.
                    break;
                }
                let a = self.trace(mask, seed, NORTH, up, backtrack, &mut traced);
                let b = self.trace(mask, seed, SOUTH, down, backtrack, &mut traced);
                // A real boundary reaches the border (or is at least half the image long).
                if a.touched_border || b.touched_border || traced.len() - mark >= h as usize / 2 {
                    break;
                }
                // The rim of a hole or a blob: forget it, go on along the ray.
                traced.truncate(mark);
            }
        }
        self.finish(mask, origin, traced)
    }

    /// The paper's baseline, the traditional eight-neighbourhood algorithm: a breadth-first
    /// search over every road pixel 8-connected to the ray origin, keeping those with a
    /// background 4-neighbour as boundary pixels, then the same sides, fits and target as
    /// [`Rena::extract`]. It visits the whole road (O(road area) instead of O(boundary));
    /// it exists for comparison (Table IV). Never panics.
    pub fn extract_bfs(&mut self, mask: &Mask) -> RenaResult {
        if mask.check_size().is_err() || mask.width < 3 || mask.height < 3 {
            return RenaResult::NoRoad(NoRoad::InvalidMask);
        }
        let Some(origin) = find_origin(mask, self.params.origin_search_fraction) else {
            return RenaResult::NoRoad(NoRoad::NoRoadAtBottom);
        };
        self.begin(mask);
        let (w, h) = (mask.width as i32, mask.height as i32);
        let white =
            |x: i32, y: i32| x >= 0 && y >= 0 && x < w && y < h && mask.get(x as u32, y as u32);
        let mut queue = std::collections::VecDeque::new();
        let mut boundary = Vec::new();
        let start = mask.index(origin.0 as u32, origin.1 as u32);
        self.visited[start] = self.stamp;
        queue.push_back(origin);
        while let Some((x, y)) = queue.pop_front() {
            let edge = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|(dx, dy)| !white(x + dx, y + dy));
            let inside_image = x > 0 && y > 0 && x < w - 1 && y < h - 1;
            if edge && inside_image {
                boundary.push((x as u32, y as u32));
            }
            for (dx, dy) in DIRS {
                let (nx, ny) = (x + dx, y + dy);
                if white(nx, ny) {
                    let i = mask.index(nx as u32, ny as u32);
                    if self.visited[i] != self.stamp {
                        self.visited[i] = self.stamp;
                        queue.push_back((nx, ny));
                    }
                }
            }
        }
        self.finish(mask, origin, boundary)
    }

    /// Clears the visited marks for a new mask (a stamp, so no per-call clearing).
    fn begin(&mut self, mask: &Mask) {
        let n = mask.pixel_count();
        if self.visited.len() != n || self.stamp == u32::MAX {
            self.visited = vec![0; n];
            self.stamp = 0;
        }
        self.stamp += 1;
    }

    fn is_visited(&self, mask: &Mask, p: (i32, i32)) -> bool {
        self.visited[mask.index(p.0 as u32, p.1 as u32)] == self.stamp
    }

    /// Follows the boundary from `seed` heading `dir` with the given sweep sense.
    fn trace(
        &mut self,
        mask: &Mask,
        seed: (i32, i32),
        dir: usize,
        sense: Sense,
        backtrack: i32,
        out: &mut Vec<(u32, u32)>,
    ) -> Trace {
        let (w, h) = (mask.width as i32, mask.height as i32);
        let white =
            |x: i32, y: i32| x >= 0 && y >= 0 && x < w && y < h && mask.get(x as u32, y as u32);
        let on_border = |p: (i32, i32)| p.0 == 0 || p.1 == 0 || p.0 == w - 1 || p.1 == h - 1;
        let mut p = seed;
        let mut d = dir;
        let going_up = dir == NORTH;
        let mut extreme = seed.1;
        let max_steps = 4 * (w + h) as usize;
        let mut touched_border = on_border(seed);
        if !self.is_visited(mask, seed) {
            let i = mask.index(seed.0 as u32, seed.1 as u32);
            self.visited[i] = self.stamp;
            out.push((seed.0 as u32, seed.1 as u32));
        }
        for _ in 0..max_steps {
            if touched_border {
                break;
            }
            // Start on the road side: 90 degrees clockwise of the heading for a
            // counter-clockwise sweep, 90 degrees counter-clockwise for a clockwise one.
            let start = match sense {
                Sense::Ccw => (d + 6) % 8,
                Sense::Cw => (d + 2) % 8,
            };
            let mut next = None;
            for k in 0..8 {
                let (i, j) = match sense {
                    Sense::Ccw => ((start + k) % 8, (start + k + 1) % 8),
                    Sense::Cw => ((start + 8 - k) % 8, (start + 16 - k - 1) % 8),
                };
                let (a, b) = (DIRS[i], DIRS[j]);
                if white(p.0 + a.0, p.1 + a.1) && !white(p.0 + b.0, p.1 + b.1) {
                    next = Some(i);
                    break;
                }
            }
            let Some(i) = next else { break };
            let q = (p.0 + DIRS[i].0, p.1 + DIRS[i].1);
            if self.is_visited(mask, q) {
                break;
            }
            // Direction constraint: no long excursions against the trace direction.
            if going_up {
                extreme = extreme.min(q.1);
                if q.1 - extreme > backtrack {
                    break;
                }
            } else {
                extreme = extreme.max(q.1);
                if extreme - q.1 > backtrack {
                    break;
                }
            }
            let idx = mask.index(q.0 as u32, q.1 as u32);
            self.visited[idx] = self.stamp;
            out.push((q.0 as u32, q.1 as u32));
            p = q;
            d = i;
            touched_border = on_border(p);
        }
        Trace { touched_border }
    }

    /// Sides, fits, agreement and the target point.
    fn finish(&mut self, mask: &Mask, origin: (i32, i32), traced: Vec<(u32, u32)>) -> RenaResult {
        let (w, h) = (mask.width, mask.height);
        let mut left_points: Vec<(u32, f64)> = Vec::with_capacity(traced.len());
        let mut right_points: Vec<(u32, f64)> = Vec::with_capacity(traced.len());
        for &(x, y) in &traced {
            if x > 0 && !mask.get(x - 1, y) {
                left_points.push((y, x as f64));
            }
            if x + 1 < w && !mask.get(x + 1, y) {
                right_points.push((y, x as f64 + 1.0));
            }
        }
        let mut left_rows = row_medians(&mut left_points, h);
        let mut right_rows = row_medians(&mut right_points, h);
        scan_rows(
            mask,
            origin,
            self.params.min_gap_px,
            &mut left_rows,
            &mut right_rows,
        );
        let p = &self.params;
        let left = fit_side(&left_rows, p);
        let right = fit_side(&right_rows, p);
        let width_fallback = self
            .width_memory_px
            .unwrap_or(p.fallback_width_fraction * w as f64);
        let (source, width_px) = match (&left, &right) {
            (None, None) => return RenaResult::NoRoad(NoRoad::NoBoundary),
            (Some(_), None) => (CentreSource::LeftOnly, width_fallback),
            (None, Some(_)) => (CentreSource::RightOnly, width_fallback),
            (Some(l), Some(r)) => match consistent_width(l, r, p.width_tolerance) {
                Some(width) => {
                    self.width_memory_px = Some(width);
                    (CentreSource::Both, width)
                }
                None if l.inliers >= r.inliers => (CentreSource::LeftOnly, width_fallback),
                None => (CentreSource::RightOnly, width_fallback),
            },
        };
        let used: Vec<&BoundaryFit> = match source {
            CentreSource::Both => [&left, &right].into_iter().flatten().collect(),
            CentreSource::LeftOnly => left.iter().collect(),
            CentreSource::RightOnly => right.iter().collect(),
        };
        let top = used
            .iter()
            .map(|f| f.y_range.0)
            .fold(f64::NEG_INFINITY, f64::max);
        let bottom = used
            .iter()
            .map(|f| f.y_range.1)
            .fold(f64::INFINITY, f64::min);
        let (top, bottom) = if top <= bottom {
            (top, bottom)
        } else {
            (bottom, top)
        };
        let wanted = p.target_row_fraction.clamp(0.0, 1.0) * h as f64;
        let target_y = wanted.clamp(top, bottom);
        let mut estimate = RoadEstimate {
            target_px: Vector2::new(0.0, target_y),
            heading_rad: 0.0,
            centre_offset_px: 0.0,
            width_px,
            source,
            left,
            right,
            boundary_pixels: traced,
            origin: (origin.0 as u32, origin.1 as u32),
            target_on_road: false,
        };
        let centre = |e: &RoadEstimate, y: f64| e.centre_x_at(y);
        let x = centre(&estimate, target_y);
        let slope = {
            let dy = 1.0;
            (centre(&estimate, target_y + dy) - centre(&estimate, target_y - dy)) / (2.0 * dy)
        };
        if let (CentreSource::Both, Some(l), Some(r)) = (source, &estimate.left, &estimate.right) {
            estimate.width_px = r.x_at(target_y) - l.x_at(target_y);
        }
        estimate.target_px = Vector2::new(x, target_y);
        estimate.heading_rad = slope.atan();
        estimate.centre_offset_px = centre(&estimate, 0.5 * h as f64) - 0.5 * w as f64;
        if !(x.is_finite() && estimate.heading_rad.is_finite()) {
            return RenaResult::NoRoad(NoRoad::NoBoundary);
        }
        estimate.target_on_road =
            x >= 0.0 && x < w as f64 && mask.get(x as u32, (target_y as u32).min(h - 1));
        RenaResult::Road(Box::new(estimate))
    }
}

/// Runs RENA once with fresh state (no remembered width).
pub fn rena(mask: &Mask, params: &RenaParams) -> RenaResult {
    Rena::new(params.clone()).extract(mask)
}

mod fit;
mod scan;

use fit::{consistent_width, fit_side, row_medians};
use scan::{find_origin, ray_transitions, scan_rows};

#[cfg(test)]
mod tests;
