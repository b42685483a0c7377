//! RENA's search for the road: the origin on the bottom rows, the rays' floor/road
//! transitions and the row scan (module docs of [`super`]).

use super::*;

/// The ray origin: the bottom-middle pixel if it is road, else the middle of the road run
/// (at least 3 px) closest to the centre in the lowest row that has one, searching the
/// bottom `search_fraction` of the rows.
pub(super) fn find_origin(mask: &Mask, search_fraction: f64) -> Option<(i32, i32)> {
    let (w, h) = (mask.width, mask.height);
    let mid = w / 2;
    if mask.get(mid, h - 1) {
        return Some((mid as i32, h as i32 - 1));
    }
    let rows = (search_fraction.clamp(0.0, 1.0) * h as f64).ceil() as u32;
    for y in (h.saturating_sub(rows.max(1))..h).rev() {
        let mut best: Option<(u32, u32)> = None;
        let mut x = 0;
        while x < w {
            if !mask.get(x, y) {
                x += 1;
                continue;
            }
            let start = x;
            while x < w && mask.get(x, y) {
                x += 1;
            }
            let centre = (start + x - 1) / 2;
            if x - start >= 3 && best.is_none_or(|(c, _)| centre.abs_diff(mid) < c.abs_diff(mid)) {
                best = Some((centre, y));
            }
        }
        if let Some((x, y)) = best {
            return Some((x as i32, y as i32));
        }
    }
    None
}

/// The white-to-black transitions along a ray, in order: each the last road pixel before a
/// background run of at least `min_gap` pixels (or before the image edge after
/// background). A ray that leaves the image on road ends without a transition.
pub(super) fn ray_transitions(
    mask: &Mask,
    origin: (i32, i32),
    angle_rad: f64,
    min_gap: u32,
) -> Vec<(i32, i32)> {
    let (w, h) = (mask.width as i32, mask.height as i32);
    let (dx, dy) = (angle_rad.sin(), -angle_rad.cos());
    let at = |t: f64| {
        let x = (origin.0 as f64 + 0.5 + dx * t).floor() as i32;
        let y = (origin.1 as f64 + 0.5 + dy * t).floor() as i32;
        (x, y)
    };
    let inside = |p: (i32, i32)| p.0 >= 0 && p.1 >= 0 && p.0 < w && p.1 < h;
    let white = |p: (i32, i32)| inside(p) && mask.get(p.0 as u32, p.1 as u32);
    let mut out = Vec::new();
    let mut last_white: Option<(i32, i32)> = None;
    let mut previous: Option<(i32, i32)> = None;
    let mut gap = 0u32;
    let mut t = 0.0;
    let max_t = (w + h) as f64 * 2.0;
    while t < max_t {
        let p = at(t);
        t += 0.5;
        if previous == Some(p) {
            continue;
        }
        previous = Some(p);
        if !inside(p) {
            // Background up to the edge counts as a transition however short it is.
            if let (Some(lw), true) = (last_white, gap > 0) {
                out.push(lw);
            }
            break;
        }
        if white(p) {
            last_white = Some(p);
            gap = 0;
        } else if let Some(lw) = last_white {
            gap += 1;
            if gap >= min_gap.max(1) {
                out.push(lw);
                last_white = None;
            }
        }
    }
    out.dedup();
    out
}

/// Fills the rows the traces left without a boundary (a trace stopped early in noise): row
/// by row upwards from the origin, the road run around the current centre estimate is
/// scanned outwards until a background run of `min_gap` pixels (so holes and specks are
/// stepped over); its ends are that row's boundaries where the image border does not cut
/// it. Stops where no road is found near the centre (the road ended or forked).
pub(super) fn scan_rows(
    mask: &Mask,
    origin: (i32, i32),
    min_gap: u32,
    left_rows: &mut [Option<f64>],
    right_rows: &mut [Option<f64>],
) {
    let w = mask.width as i32;
    let gap = min_gap.max(1) as i32;
    let white = |x: i32, y: i32| x >= 0 && x < w && mask.get(x as u32, y as u32);
    let mut centre = origin.0;
    let mut reach = 2 * gap;
    for y in (0..=origin.1).rev() {
        let row = y as usize;
        // Both sides traced: nothing to fill, just follow the centre.
        if let (Some(l), Some(r)) = (left_rows[row], right_rows[row])
            && l < r
        {
            centre = (0.5 * (l + r)) as i32;
            reach = ((0.5 * (r - l)) as i32).max(2 * gap);
            continue;
        }
        // Start on road: the centre, or the nearest road pixel within half the last row's
        // road (a hole may cover the centre).
        let Some(start) = (0..=reach)
            .flat_map(|d| [centre - d, centre + d])
            .find(|&x| white(x, y))
        else {
            break;
        };
        // Walk outwards over holes shorter than `gap`; `None` when the border cuts the run.
        let walk = |step: i32| -> (i32, bool) {
            let (mut x, mut last_white, mut run) = (start, start, 0);
            loop {
                x += step;
                if x < 0 || x >= w {
                    return (last_white, run > 0);
                }
                if white(x, y) {
                    last_white = x;
                    run = 0;
                } else {
                    run += 1;
                    if run >= gap {
                        return (last_white, true);
                    }
                }
            }
        };
        let (left, left_found) = walk(-1);
        let (right, right_found) = walk(1);
        if left_found && left > 0 && left_rows[row].is_none() {
            left_rows[row] = Some(left as f64);
        }
        if right_found && right < w - 1 && right_rows[row].is_none() {
            right_rows[row] = Some(right as f64 + 1.0);
        }
        let l = left_rows[row].map_or(left, |v| v as i32);
        let r = right_rows[row].map_or(right, |v| v as i32 - 1);
        (centre, reach) = if l <= r {
            ((l + r) / 2, ((r - l) / 2).max(2 * gap))
        } else {
            (start, 2 * gap)
        };
    }
}
