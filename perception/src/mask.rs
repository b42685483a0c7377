//! Binary masks: the message a segmentation stage hands to geometry.
//!
//! A [`Mask`] holds one byte per pixel, 1 for the positive class (free floor, road,
//! workpiece...) and 0 for everything else, row-major with row 0 at the top. It is built
//! from a class-id image and the set of class ids that count as positive. Morphology lives
//! in [`crate::morphology`], connected components in [`crate::components`], scores in
//! [`crate::metrics`]. Readers treat any non-zero byte as positive; everything in this crate
//! writes only 0 and 1.

use serde::{Deserialize, Serialize};

use crate::error::{PerceptionError, Result, check_len};

/// A binary image: `data[y * width + x]` is 1 where pixel (x, y) belongs to the positive
/// class, 0 elsewhere.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` bytes, each 0 or 1.
    pub data: Vec<u8>,
}

impl Mask {
    /// An all-zero mask of the given size.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize],
        }
    }

    /// Wraps `data`, checking its length and that every byte is 0 or 1.
    pub fn from_data(width: u32, height: u32, data: Vec<u8>) -> Result<Self> {
        check_len("mask", width, height, 1, data.len())?;
        if let Some((index, &value)) = data.iter().enumerate().find(|&(_, &b)| b > 1) {
            return Err(PerceptionError::MaskValue { index, value });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// A mask that is 1 wherever `class_ids` holds one of `positive`.
    pub fn from_class_ids(
        width: u32,
        height: u32,
        class_ids: &[u8],
        positive: &[u8],
    ) -> Result<Self> {
        let mut mask = Self::default();
        mask.set_from_class_ids(width, height, class_ids, positive)?;
        Ok(mask)
    }

    /// Refills this mask from a class-id image, reusing its buffer (no allocation once the
    /// size is stable).
    pub fn set_from_class_ids(
        &mut self,
        width: u32,
        height: u32,
        class_ids: &[u8],
        positive: &[u8],
    ) -> Result<()> {
        check_len("class-id image", width, height, 1, class_ids.len())?;
        let mut lookup = [0u8; 256];
        for &c in positive {
            lookup[usize::from(c)] = 1;
        }
        self.resize(width, height);
        for (m, &c) in self.data.iter_mut().zip(class_ids) {
            *m = lookup[usize::from(c)];
        }
        Ok(())
    }

    /// A mask with pixel (x, y) set to `positive(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut positive: impl FnMut(u32, u32) -> bool) -> Self {
        let mut mask = Self::new(width, height);
        for y in 0..height {
            for x in 0..width {
                let i = mask.index(x, y);
                mask.data[i] = u8::from(positive(x, y));
            }
        }
        mask
    }

    /// Sets the size, keeping the buffer's capacity. Contents are unspecified afterwards
    /// (callers overwrite every pixel).
    pub fn resize(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
        self.data.resize(width as usize * height as usize, 0);
    }

    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Index of pixel (x, y) in `data`.
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// Whether pixel (x, y) is positive; `false` outside the mask.
    pub fn get(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height && self.data[self.index(x, y)] != 0
    }

    /// Sets pixel (x, y); does nothing outside the mask.
    pub fn set(&mut self, x: u32, y: u32, positive: bool) {
        if x < self.width && y < self.height {
            let i = self.index(x, y);
            self.data[i] = u8::from(positive);
        }
    }

    /// Number of positive pixels.
    pub fn count_positive(&self) -> usize {
        self.data.iter().filter(|&&b| b != 0).count()
    }

    /// Swaps the classes: positive becomes 0, everything else 1.
    pub fn invert(&mut self) {
        for b in &mut self.data {
            *b = u8::from(*b == 0);
        }
    }

    /// Checks that `data` matches the stated size.
    pub fn check_size(&self) -> Result<()> {
        check_len("mask", self.width, self.height, 1, self.data.len())
    }

    /// Fails unless `other` has the same size as `self`.
    pub fn check_same_size(&self, other: &Mask, what: &str) -> Result<()> {
        self.check_size()?;
        other.check_size()?;
        if (self.width, self.height) == (other.width, other.height) {
            Ok(())
        } else {
            Err(PerceptionError::SizeMismatch {
                what: what.to_owned(),
                left_width: self.width,
                left_height: self.height,
                right_width: other.width,
                right_height: other.height,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_ids_select_the_positive_set() {
        let ids = [0, 1, 2, 3, 1, 7];
        let m = Mask::from_class_ids(3, 2, &ids, &[1, 7]).expect("sizes agree");
        assert_eq!(m.data, vec![0, 1, 0, 0, 1, 1]);
        assert!(m.get(1, 0) && !m.get(0, 1) && !m.get(5, 5));
        assert_eq!(m.count_positive(), 3);
    }

    #[test]
    fn bad_sizes_and_values_are_rejected() {
        assert!(Mask::from_class_ids(3, 3, &[0; 6], &[1]).is_err());
        assert_eq!(
            Mask::from_data(2, 1, vec![0, 2]),
            Err(PerceptionError::MaskValue { index: 1, value: 2 })
        );
        let a = Mask::new(2, 2);
        assert!(a.check_same_size(&Mask::new(2, 3), "a vs b").is_err());
    }

    #[test]
    fn refill_reuses_the_buffer() {
        let mut m = Mask::new(4, 4);
        let cap = m.data.capacity();
        m.set_from_class_ids(2, 2, &[1, 0, 0, 1], &[1]).expect("ok");
        assert_eq!(m.data, vec![1, 0, 0, 1]);
        assert_eq!(m.data.capacity(), cap);
        m.invert();
        assert_eq!(m.data, vec![0, 1, 1, 0]);
    }
}
