//! Connected components of a mask, with areas.
//!
//! Input: a [`Mask`]. Output: one label per pixel (0 for negative pixels, 1..=n for the n
//! components in raster order of their first pixel) and the area of each component. Used to
//! drop segmentation speckle or keep the floor patch the robot stands on. A flood fill with
//! an explicit stack held in the [`Components`] value, so it is O(pixels) and allocates
//! nothing once sizes are stable.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::mask::Mask;

/// Which neighbours touch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Connectivity {
    /// Edge neighbours only (left, right, up, down).
    Four,
    /// Edge and corner neighbours.
    Eight,
}

/// The labelling of one mask, and the scratch space to compute the next one.
#[derive(Clone, Debug, Default)]
pub struct Components {
    /// Width of the labelled mask in pixels.
    pub width: u32,
    /// Height of the labelled mask in pixels.
    pub height: u32,
    /// Per pixel: 0 for negative pixels, else the component label in 1..=count.
    pub labels: Vec<u32>,
    /// `areas[l - 1]` is the number of pixels carrying label `l`.
    pub areas: Vec<u32>,
    /// Flood-fill stack of pixel indices.
    stack: Vec<u32>,
}

impl Components {
    /// Empty; the first [`Components::label`] sizes it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Labels the positive pixels of `mask` and returns the number of components.
    pub fn label(&mut self, mask: &Mask, connectivity: Connectivity) -> Result<usize> {
        mask.check_size()?;
        let (w, h) = (mask.width as usize, mask.height as usize);
        self.width = mask.width;
        self.height = mask.height;
        self.labels.clear();
        self.labels.resize(w * h, 0);
        self.areas.clear();
        let neighbours: &[(isize, isize)] = match connectivity {
            Connectivity::Four => &[(-1, 0), (1, 0), (0, -1), (0, 1)],
            Connectivity::Eight => &[
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ],
        };
        for start in 0..w * h {
            if mask.data[start] == 0 || self.labels[start] != 0 {
                continue;
            }
            let label = self.areas.len() as u32 + 1;
            let mut area = 0u32;
            self.labels[start] = label;
            self.stack.push(start as u32);
            while let Some(i) = self.stack.pop() {
                area += 1;
                let (x, y) = ((i as usize % w) as isize, (i as usize / w) as isize);
                for &(dx, dy) in neighbours {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let n = ny as usize * w + nx as usize;
                    if mask.data[n] != 0 && self.labels[n] == 0 {
                        self.labels[n] = label;
                        self.stack.push(n as u32);
                    }
                }
            }
            self.areas.push(area);
        }
        Ok(self.areas.len())
    }

    /// Number of components found by the last [`Components::label`].
    pub fn count(&self) -> usize {
        self.areas.len()
    }

    /// Area in pixels of component `label` (1-based), or `None` if there is no such label.
    pub fn area(&self, label: u32) -> Option<u32> {
        let i = usize::try_from(label).ok()?.checked_sub(1)?;
        self.areas.get(i).copied()
    }

    /// The label of the largest component (the first one on ties), or `None` when the mask
    /// had no positive pixel.
    pub fn largest(&self) -> Option<u32> {
        let mut best: Option<(usize, u32)> = None;
        for (i, &a) in self.areas.iter().enumerate() {
            if best.is_none_or(|(_, b)| a > b) {
                best = Some((i, a));
            }
        }
        best.map(|(i, _)| i as u32 + 1)
    }

    /// Writes into `out` the pixels of every component whose area is at least
    /// `min_area_px`: removes specks smaller than that.
    pub fn keep_at_least(&self, min_area_px: u32, out: &mut Mask) {
        out.resize(self.width, self.height);
        for (o, &l) in out.data.iter_mut().zip(&self.labels) {
            *o = u8::from(self.area(l).is_some_and(|a| a >= min_area_px));
        }
    }

    /// Writes into `out` the pixels carrying `label`.
    pub fn select(&self, label: u32, out: &mut Mask) {
        out.resize(self.width, self.height);
        for (o, &l) in out.data.iter_mut().zip(&self.labels) {
            *o = u8::from(l != 0 && l == label);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(rows: &[&str]) -> Mask {
        Mask::from_fn(rows[0].len() as u32, rows.len() as u32, |x, y| {
            rows[y as usize].as_bytes()[x as usize] == b'#'
        })
    }

    /// Union-find over all positive pixel pairs: an independent reference.
    fn reference_areas(mask: &Mask, eight: bool) -> Vec<u32> {
        let n = mask.pixel_count();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        let (w, h) = (mask.width as i64, mask.height as i64);
        for y in 0..h {
            for x in 0..w {
                for (dx, dy) in [(1, 0), (0, 1), (1, 1), (-1, 1)] {
                    let diagonal = dx != 0 && dy != 0;
                    let (nx, ny) = (x + dx, y + dy);
                    if (diagonal && !eight) || nx < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    if mask.get(x as u32, y as u32) && mask.get(nx as u32, ny as u32) {
                        let a = find(&mut parent, (y * w + x) as usize);
                        let b = find(&mut parent, (ny * w + nx) as usize);
                        parent[a] = b;
                    }
                }
            }
        }
        let mut sizes = vec![0u32; n];
        for i in 0..n {
            if mask.data[i] != 0 {
                let r = find(&mut parent, i);
                sizes[r] += 1;
            }
        }
        let mut out: Vec<u32> = sizes.into_iter().filter(|&s| s > 0).collect();
        out.sort_unstable();
        out
    }

    #[test]
    fn diagonal_neighbours_join_only_with_eight_connectivity() {
        let m = parse(&["#..##", ".#..#", "....."]);
        let mut c = Components::new();
        assert_eq!(c.label(&m, Connectivity::Four), Ok(3));
        assert_eq!(c.areas, vec![1, 3, 1]);
        assert_eq!(c.label(&m, Connectivity::Eight), Ok(2));
        assert_eq!(c.areas, vec![2, 3]);
        assert_eq!(c.largest(), Some(2));
        assert_eq!(c.area(1), Some(2));
        assert_eq!(c.area(0), None);
        let mut kept = Mask::default();
        c.keep_at_least(3, &mut kept);
        assert_eq!(kept, parse(&["...##", "....#", "....."]));
    }

    #[test]
    fn areas_match_union_find_on_random_masks() {
        let mut seed = 3u64;
        let mut c = Components::new();
        for trial in 0..40u32 {
            let m = Mask::from_fn(5 + trial % 13, 4 + trial % 9, |_, _| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 33) % 100 < 45
            });
            for (conn, eight) in [(Connectivity::Four, false), (Connectivity::Eight, true)] {
                c.label(&m, conn).expect("sized");
                let mut got = c.areas.clone();
                got.sort_unstable();
                assert_eq!(got, reference_areas(&m, eight));
                let total: u32 = c.areas.iter().sum();
                assert_eq!(total as usize, m.count_positive());
            }
        }
        assert_eq!(c.label(&Mask::new(3, 3), Connectivity::Four), Ok(0));
        let broken = Mask {
            width: 3,
            height: 3,
            data: vec![1; 4],
        };
        assert!(c.label(&broken, Connectivity::Four).is_err());
        assert_eq!(c.largest(), None);
    }
}
