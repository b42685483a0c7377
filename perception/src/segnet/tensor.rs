//! A dense f32 tensor in NCHW layout (batch, channel, row, column), row-major.
//!
//! Nothing but storage and shape: the layers in [`super::layers`] do the arithmetic.

/// A batch of feature maps: `data[((b * c + ch) * h + y) * w + x]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tensor {
    /// Batch size.
    pub n: usize,
    /// Channels.
    pub c: usize,
    /// Height (rows).
    pub h: usize,
    /// Width (columns).
    pub w: usize,
    /// `n * c * h * w` values.
    pub data: Vec<f32>,
}

impl Tensor {
    /// An all-zero tensor.
    pub fn zeros(n: usize, c: usize, h: usize, w: usize) -> Self {
        Self {
            n,
            c,
            h,
            w,
            data: vec![0.0; n * c * h * w],
        }
    }

    /// Wraps `data`; panics if its length does not match (a programming error, never user
    /// input).
    pub fn from_vec(n: usize, c: usize, h: usize, w: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), n * c * h * w, "tensor data length");
        Self { n, c, h, w, data }
    }

    /// A zero tensor of the same shape.
    pub fn zeros_like(&self) -> Self {
        Self::zeros(self.n, self.c, self.h, self.w)
    }

    /// `h * w`.
    pub fn plane(&self) -> usize {
        self.h * self.w
    }

    /// Values per batch item, `c * h * w`.
    pub fn item_len(&self) -> usize {
        self.c * self.h * self.w
    }

    /// The values of batch item `b`.
    pub fn item(&self, b: usize) -> &[f32] {
        let l = self.item_len();
        &self.data[b * l..(b + 1) * l]
    }

    /// The values of batch item `b`, mutable.
    pub fn item_mut(&mut self, b: usize) -> &mut [f32] {
        let l = self.item_len();
        &mut self.data[b * l..(b + 1) * l]
    }

    /// `(n, c, h, w)`.
    pub fn shape(&self) -> (usize, usize, usize, usize) {
        (self.n, self.c, self.h, self.w)
    }

    /// Element-wise `self += other` (same shape).
    pub fn add_assign(&mut self, other: &Tensor) {
        assert_eq!(self.shape(), other.shape(), "tensor add shapes");
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += b;
        }
    }
}
