//! The ground rays of
//! [`ObstacleMode::NearestBoundary`](super::ObstacleMode::NearestBoundary).

use super::{BevSpec, NO_PIXEL, NO_RAY, pixel_index};
use crate::homography::Homography;

/// The ground rays of
/// [`ObstacleMode::NearestBoundary`](super::ObstacleMode::NearestBoundary): straight lines
/// from the viewpoint, at azimuths close enough that neighbours are at most half a cell
/// apart at the view range, each sampled every half cell at the pixel its ground point maps
/// to, as far as it stays in the image. A frame's obstacle boundary on a ray is the range of
/// its first non-floor sample; a cell takes the boundary of the ray nearest its centre's
/// azimuth and compares it with its centre's range. A ray that grazes an obstacle's edge
/// takes the hits of the rays beside it into account (see
/// [`BevProjector::project`](super::BevProjector::project)).
///
/// The rays are explicit (not chains of cells, each a cell nearer the viewpoint): a chain
/// snaps to cell centres at every step, so its azimuth drifts (by up to 0.7 cells over the
/// range per step, which adds up near the viewpoint), and a chain that drifts past an
/// obstacle's corner sees the floor beside it and then the obstacle's top far behind it.
#[derive(Clone, Debug, Default)]
pub(super) struct Rays {
    /// Sample spacing along a ray, metres.
    pub(super) step_m: f64,
    /// Per ray, where its runs of visible samples lie in `run_pixel` and `run_start`.
    pub(super) spans: Vec<RaySpan>,
    /// The visible samples, ray after ray, as runs of consecutive samples that fall in
    /// one pixel (far from the camera a pixel's footprint holds several samples): the
    /// run's pixel index.
    pub(super) run_pixel: Vec<u32>,
    /// The run's first sample, counted from the ray's first visible one.
    pub(super) run_start: Vec<u32>,
    /// Per cell, the ray nearest its centre's azimuth, or [`NO_RAY`].
    pub(super) cell_ray: Vec<u32>,
    /// Per cell, its centre's distance from the viewpoint, metres.
    pub(super) cell_range_m: Vec<f64>,
    /// Per ray, the range of the last frame's first non-floor sample (infinite if none).
    pub(super) first_hit_m: Vec<f64>,
    /// Per ray, the image row of that sample ([`NO_PIXEL`] if none).
    pub(super) hit_row: Vec<u32>,
    /// Per ray, whether its hit is solid (see
    /// [`BevProjector::project`](super::BevProjector::project)).
    pub(super) solid: Vec<bool>,
    /// Per ray that hits, its boundary (see
    /// [`BevProjector::project`](super::BevProjector::project)); infinite if none.
    pub(super) boundary_m: Vec<f64>,
    /// Rays in a pixel's width (the median over the rays at their nearest sample).
    pub(super) rays_per_pixel: usize,
}

/// One ray's visible samples: sample `start + k` is at range `(start + k) * step_m`; its
/// runs are `first..first + len` of [`Rays::run_pixel`] and [`Rays::run_start`] (run `i`
/// covers samples `start + run_start[i]` up to the next run's).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct RaySpan {
    pub(super) start: u32,
    pub(super) first: u32,
    pub(super) len: u32,
}

impl Rays {
    pub(super) fn new(
        spec: &BevSpec,
        lookup: &[u32],
        image_width: u32,
        image_height: u32,
        ground_to_pixel: &Homography,
    ) -> Self {
        let v = spec.viewpoint_m;
        let cells = (0..lookup.len()).map(|i| {
            let (ix, iy) = (i % spec.cells_x as usize, i / spec.cells_x as usize);
            spec.cell_center(ix as u32, iy as u32) - v
        });
        let cell_range_m: Vec<f64> = cells.clone().map(|d| d.norm()).collect();
        let azimuths: Vec<f64> = cells.map(|d| d.y.atan2(d.x)).collect();
        // The rays span the azimuths of the seen cells.
        let seen = || (0..lookup.len()).filter(|&i| lookup[i] != NO_PIXEL);
        let lo = seen().map(|i| azimuths[i]).fold(f64::INFINITY, f64::min);
        let hi = seen()
            .map(|i| azimuths[i])
            .fold(f64::NEG_INFINITY, f64::max);
        let max_range = seen().map(|i| cell_range_m[i]).fold(0.0, f64::max) + spec.cell_m;
        if seen().next().is_none() {
            return Self::default();
        }
        let spacing = (0.5 * spec.cell_m / max_range).min(0.01);
        let count = ((hi - lo) / spacing).ceil() as usize + 1;
        let step_m = 0.5 * spec.cell_m;
        let steps = (max_range / step_m).ceil() as u32;
        let mut spans = Vec::with_capacity(count);
        let (mut run_pixel, mut run_start, mut samples) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..count {
            let azimuth = lo + k as f64 * spacing;
            let dir = nalgebra::Vector2::new(azimuth.cos(), azimuth.sin());
            let pixel = |j: u32| {
                let p = v + dir * (f64::from(j) * step_m);
                ground_to_pixel
                    .apply_in_front(&p)
                    .and_then(|q| pixel_index(&q, image_width, image_height))
            };
            // The visible stretch: from the first sample in the image to the last one
            // before it leaves the image again.
            let first = run_pixel.len() as u32;
            let start = (0..steps).find(|&j| pixel(j).is_some()).unwrap_or(steps);
            samples.clear();
            samples.extend((start..steps).map_while(pixel));
            for (k, &p) in samples.iter().enumerate() {
                if k == 0 || samples[k - 1] != p {
                    run_pixel.push(p);
                    run_start.push(k as u32);
                }
            }
            spans.push(RaySpan {
                start,
                first,
                len: run_pixel.len() as u32 - first,
            });
        }
        // Pixels per ray: the image distance between neighbouring rays at their first
        // visible sample, the median over the rays.
        let image_point = |k: usize, j: u32| {
            let azimuth = lo + k as f64 * spacing;
            let p =
                v + nalgebra::Vector2::new(azimuth.cos(), azimuth.sin()) * (f64::from(j) * step_m);
            ground_to_pixel.apply_in_front(&p)
        };
        let mut gaps: Vec<f64> = (1..count)
            .filter(|&k| spans[k].len > 0)
            .filter_map(|k| {
                let j = spans[k].start;
                Some((image_point(k, j)? - image_point(k - 1, j)?).norm())
            })
            .collect();
        gaps.sort_by(f64::total_cmp);
        let pixels_per_ray = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
        let rays_per_pixel = if pixels_per_ray.is_finite() && pixels_per_ray > 0.0 {
            (1.0 / pixels_per_ray).ceil().min(count as f64) as usize
        } else {
            0
        };
        let cell_ray = (0..lookup.len())
            .map(|i| {
                let k = ((azimuths[i] - lo) / spacing).round();
                if lookup[i] == NO_PIXEL || !(0.0..count as f64).contains(&k) {
                    NO_RAY
                } else {
                    k as u32
                }
            })
            .collect();
        Self {
            step_m,
            first_hit_m: vec![f64::INFINITY; spans.len()],
            hit_row: vec![NO_PIXEL; spans.len()],
            solid: vec![false; spans.len()],
            boundary_m: vec![f64::INFINITY; spans.len()],
            rays_per_pixel,
            spans,
            run_pixel,
            run_start,
            cell_ray,
            cell_range_m,
        }
    }
}
