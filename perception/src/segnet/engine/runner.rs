//! The [`Engine`]: buffers for every stage, allocated once, and the per-frame pass (the
//! stages are listed in [`super`]).

use super::super::error::{Result, SegnetError};
use super::super::layers::Bilinear;
use super::super::layers::resample::{
    adaptive_avg_pool_hwc, adaptive_avg_pool_image, maxpool2_image,
};
use super::super::models::{Model, normalize_value};
use super::bits::{BinConv, Packed};
use super::fold::{self, FoldedConv, FoldedKind, FoldedNet};
use super::real::{Backend, RealConv};
use super::simd::{KernelPath, add_in_place as add, max_pool_pairs, tanh_in_place, transpose16};
use crate::mask::Mask;

/// Fails unless `rgb` holds `width * height * 3` bytes.
pub(crate) fn check_frame(rgb: &[u8], width: u32, height: u32) -> Result<()> {
    check_pixels(rgb, 3, width, height)
}

fn check_pixels(pixels: &[u8], bytes_per_pixel: usize, width: u32, height: u32) -> Result<()> {
    let need = width as usize * height as usize * bytes_per_pixel;
    if pixels.len() == need {
        Ok(())
    } else {
        let what = if bytes_per_pixel == 4 { "rgba" } else { "rgb" };
        Err(SegnetError::Dataset(format!(
            "{what} frame {width}x{height} needs {need} bytes, got {}",
            pixels.len()
        )))
    }
}

/// A convolution stage with f32 input and output: binary (packs its input) or real.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // reason: a handful per engine, built once; no moves per frame
enum Stage {
    Binary {
        conv: BinConv,
        input: Packed,
        row: Vec<u64>,
    },
    Real(RealConv),
}

impl Stage {
    fn new(f: &FoldedConv, h: usize, w: usize) -> Self {
        match &f.kind {
            FoldedKind::Binary { signs, scale, bias } => Stage::Binary {
                conv: BinConv::from_parts(f, signs, scale, bias, h, w),
                input: Packed::new(f.cin, h, w, f.pad),
                row: vec![0; w],
            },
            FoldedKind::Real { weight, bias } => {
                Stage::Real(RealConv::from_parts(f, weight, bias, h, w, Backend::Gemm))
            }
        }
    }

    fn run(&mut self, path: KernelPath, x: &[f32], out: &mut [f32]) {
        match self {
            Stage::Binary { conv, input, row } => {
                input.pack_from(x, row);
                conv.run_f32(path, input, out);
            }
            Stage::Real(r) => r.run(x, out),
        }
    }

    /// [`Stage::run`] on a pixel-major `[h, w, c]` input; binary stages only.
    fn run_hwc(&mut self, path: KernelPath, x: &[f32], out: &mut [f32]) {
        match self {
            Stage::Binary { conv, input, .. } => {
                input.pack_from_hwc(x);
                conv.run_f32(path, input, out);
            }
            Stage::Real(_) => unreachable!("pixel-major streams feed binary stages only"),
        }
    }
}

/// One basic block with its buffers.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // reason: a handful per engine, built once; no moves per frame
enum Block {
    Binary {
        conv1: BinConv,
        conv2: BinConv,
        down: Option<BinConv>,
        x_bits: Packed,
        h_bits: Packed,
        shortcut: Vec<f32>,
    },
    Real {
        conv1: RealConv,
        conv2: RealConv,
        down: Option<RealConv>,
        hidden: Vec<f32>,
        shortcut: Vec<f32>,
    },
}

/// Output `(c, h, w)` of a block on a `(c, h, w)` input.
fn block_out(b: &fold::FoldedBlock, h: usize, w: usize) -> (usize, usize, usize) {
    let (ho, wo) = b.conv1.out_hw(h, w);
    (b.conv2.cout, ho, wo)
}

impl Block {
    fn new(b: &fold::FoldedBlock, h: usize, w: usize) -> Result<Self> {
        let (c, ho, wo) = block_out(b, h, w);
        let down = b.down.as_ref();
        let kinds = (&b.conv1.kind, &b.conv2.kind, down.map(|d| &d.kind));
        match kinds {
            (
                FoldedKind::Binary { .. },
                FoldedKind::Binary { .. },
                None | Some(FoldedKind::Binary { .. }),
            ) => Ok(Block::Binary {
                conv1: BinConv::new(&b.conv1, h, w).ok_or_else(mixed_block)?,
                conv2: BinConv::new(&b.conv2, ho, wo).ok_or_else(mixed_block)?,
                down: down.and_then(|d| BinConv::new(d, h, w)),
                x_bits: Packed::new(b.conv1.cin, h, w, b.conv1.pad),
                h_bits: Packed::new(b.conv1.cout, ho, wo, b.conv2.pad),
                shortcut: vec![0.0; c * ho * wo],
            }),
            (
                FoldedKind::Real { .. },
                FoldedKind::Real { .. },
                None | Some(FoldedKind::Real { .. }),
            ) => Ok(Block::Real {
                conv1: RealConv::new(&b.conv1, h, w, Backend::Gemm).ok_or_else(mixed_block)?,
                conv2: RealConv::new(&b.conv2, ho, wo, Backend::Gemm).ok_or_else(mixed_block)?,
                down: down.and_then(|d| RealConv::new(d, h, w, Backend::Gemm)),
                hidden: vec![0.0; b.conv1.cout * ho * wo],
                shortcut: vec![0.0; c * ho * wo],
            }),
            _ => Err(mixed_block()),
        }
    }

    fn run(&mut self, path: KernelPath, x: &[f32], out: &mut [f32]) {
        match self {
            Block::Binary {
                conv1,
                conv2,
                down,
                x_bits,
                h_bits,
                shortcut,
            } => {
                x_bits.pack_from_hwc(x);
                conv1.run_bits(path, x_bits, h_bits);
                let residual = match down {
                    Some(d) => {
                        d.run_f32_hwc(path, x_bits, shortcut);
                        &shortcut[..]
                    }
                    None => x,
                };
                conv2.run_f32_hwc_add(path, h_bits, residual, out);
            }
            Block::Real {
                conv1,
                conv2,
                down,
                hidden,
                shortcut,
            } => {
                conv1.run(x, hidden);
                tanh_in_place(hidden);
                conv2.run(hidden, out);
                match down {
                    Some(d) => {
                        d.run(x, shortcut);
                        add(out, shortcut);
                    }
                    None => add(out, x),
                }
            }
        }
    }
}

fn mixed_block() -> SegnetError {
    SegnetError::Engine("a block mixes binary and real-valued convolutions".into())
}

/// `dst[j * rows + i] = src[i * cols + j]` for a `rows x cols` row-major `src`.
fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut [f32]) {
    let src = &src[..rows * cols];
    for (j, d) in dst.chunks_exact_mut(rows).take(cols).enumerate() {
        for (v, &s) in d.iter_mut().zip(src[j..].iter().step_by(cols)) {
            *v = s;
        }
    }
}

/// 2x2 max pooling, tanh and the transpose to pixel-major `[h / 2, w / 2, c]` of a
/// `[c, h, w]` map, one output row at a time through `row` (`c * w / 2`): the values of
/// [`maxpool2_image`], [`tanh_in_place`] and [`transpose`] in turn (the same maxima in
/// the same order), with contiguous reads.
fn maxpool2_tanh_hwc(x: &[f32], c: usize, h: usize, w: usize, row: &mut [f32], out: &mut [f32]) {
    let (ho, wo) = (h / 2, w / 2);
    let row = &mut row[..c * wo];
    for (oy, dst) in out.chunks_exact_mut(wo * c).take(ho).enumerate() {
        for (ch, r) in row.chunks_exact_mut(wo).enumerate() {
            let top = &x[ch * h * w + 2 * oy * w..][..2 * wo];
            let bot = &x[ch * h * w + (2 * oy + 1) * w..][..2 * wo];
            max_pool_pairs(top, bot, r);
        }
        tanh_in_place(row);
        if c != 16 || !transpose16(row, wo, dst) {
            transpose(row, c, wo, dst);
        }
    }
}

/// One PSP level with its buffers.
#[derive(Clone, Debug)]
struct PspLevel {
    bins: usize,
    stage: Stage,
    pooled: Vec<f32>,
    out: Vec<f32>,
    /// `out` pixel-major (pixel-major encoders).
    out_hwc: Vec<f32>,
    up: Bilinear,
}

/// The engine (see the module docs).
#[derive(Clone, Debug)]
pub struct Engine {
    path: KernelPath,
    width: usize,
    height: usize,
    /// `normalize_value` of every byte.
    lut: [f32; 256],
    stem: RealConv,
    stem_out: Vec<f32>,
    stem_c: usize,
    /// One row of the pooled stem output, `[c, w]` (pixel-major encoders).
    pool_row: Vec<f32>,
    /// Whether the encoder's blocks and the decoder's fuse are binary: the blocks then
    /// pass pixel-major `[h, w, c]` streams (contiguous packing and stores), from the
    /// stem's pooling to the fuse's concat.
    pixel_major: bool,
    /// `streams[0]` is the encoder input, `streams[i + 1]` block i's output.
    streams: Vec<Vec<f32>>,
    /// Per-channel sums of one PSP bin.
    pool_acc: Vec<f32>,
    blocks: Vec<Block>,
    feat: (usize, usize, usize),
    psp: Vec<PspLevel>,
    concat: Vec<f32>,
    fuse: Stage,
    fused: Vec<f32>,
    head: RealConv,
    logits: Vec<f32>,
    diff: Vec<f32>,
    up: Bilinear,
    /// Scratch of every [`Bilinear::plane_with`] (the largest of them).
    up_rows: Vec<f32>,
    out: Vec<f32>,
}

impl Engine {
    /// Builds an engine for `width x height` frames on kernel `path`.
    pub fn new(net: &FoldedNet, width: u32, height: u32, path: KernelPath) -> Result<Self> {
        if !path.is_available() {
            return Err(SegnetError::Engine(format!(
                "kernel path {} is not available on this CPU",
                path.name()
            )));
        }
        let (w, h) = (width as usize, height as usize);
        let stem = RealConv::new(&net.stem, h, w, Backend::Direct)
            .ok_or_else(|| SegnetError::Engine("the stem must be real-valued".into()))?;
        let (sh, sw) = stem.out_hw();
        let (ph, pw) = (sh / 2, sw / 2);
        if ph == 0 || pw == 0 {
            return Err(SegnetError::Engine(format!(
                "frame {width}x{height} is too small"
            )));
        }
        let pixel_major =
            net.blocks.first().is_some_and(|b| b.conv1.is_binary()) && net.fuse.is_binary();
        let mut streams = vec![vec![0.0; net.stem.cout * ph * pw]];
        let mut blocks = Vec::new();
        let (mut c, mut fh, mut fw) = (net.stem.cout, ph, pw);
        for b in &net.blocks {
            blocks.push(Block::new(b, fh, fw)?);
            (c, fh, fw) = block_out(b, fh, fw);
            streams.push(vec![0.0; c * fh * fw]);
        }
        let plane = fh * fw;
        let psp: Vec<PspLevel> = net
            .psp
            .iter()
            .map(|(bins, f)| PspLevel {
                bins: *bins,
                stage: Stage::new(f, *bins, *bins),
                pooled: vec![0.0; c * bins * bins],
                out: vec![0.0; f.cout * bins * bins],
                out_hwc: vec![0.0; f.cout * bins * bins],
                up: Bilinear::new(*bins, *bins, fh, fw),
            })
            .collect();
        let up_rows = psp
            .iter()
            .map(|l| l.up.scratch_len())
            .chain([fh * w])
            .max()
            .unwrap_or(0);
        let cat_c = c + net.psp.iter().map(|(_, f)| f.cout).sum::<usize>();
        let head = RealConv::new(&net.head, fh, fw, Backend::Direct)
            .ok_or_else(|| SegnetError::Engine("the head must be real-valued".into()))?;
        Ok(Self {
            path,
            width: w,
            height: h,
            lut: std::array::from_fn(|v| normalize_value(v as u8)),
            stem_out: vec![0.0; stem.out_len()],
            stem,
            stem_c: net.stem.cout,
            pool_row: vec![0.0; net.stem.cout * pw],
            pixel_major,
            pool_acc: vec![0.0; c],
            streams,
            blocks,
            feat: (c, fh, fw),
            psp,
            concat: vec![0.0; cat_c * plane],
            fuse: Stage::new(&net.fuse, fh, fw),
            fused: vec![0.0; net.fuse.cout * plane],
            logits: vec![0.0; 2 * plane],
            head,
            diff: vec![0.0; plane],
            up_rows: vec![0.0; up_rows],
            up: Bilinear::new(fh, fw, h, w),
            out: vec![0.0; w * h],
        })
    }

    /// Folds `model` and builds an engine on the fastest kernel path.
    pub fn from_model(model: &Model, width: u32, height: u32) -> Result<Self> {
        Self::new(
            &FoldedNet::from_model(model)?,
            width,
            height,
            KernelPath::detect(),
        )
    }

    /// The kernel path in use.
    pub fn path(&self) -> KernelPath {
        self.path
    }

    /// Segments one frame into `mask` (resized to the frame; no allocation once it is).
    pub fn segment(&mut self, rgb: &[u8], width: u32, height: u32, mask: &mut Mask) -> Result<()> {
        self.segment_pixels(rgb, 3, width, height, mask)
    }

    /// [`Engine::segment`] on an RGBA frame (alpha ignored), as the renderer reads it back:
    /// the same mask, without a copy to RGB first.
    pub fn segment_rgba(
        &mut self,
        rgba: &[u8],
        width: u32,
        height: u32,
        mask: &mut Mask,
    ) -> Result<()> {
        self.segment_pixels(rgba, 4, width, height, mask)
    }

    fn segment_pixels(
        &mut self,
        pixels: &[u8],
        bytes_per_pixel: usize,
        width: u32,
        height: u32,
        mask: &mut Mask,
    ) -> Result<()> {
        if (width as usize, height as usize) != (self.width, self.height) {
            return Err(SegnetError::FrameSize {
                what: "engine input",
                expected_width: self.width as u32,
                expected_height: self.height as u32,
                width,
                height,
            });
        }
        check_pixels(pixels, bytes_per_pixel, width, height)?;
        self.forward(pixels, bytes_per_pixel);
        mask.resize(width, height);
        for (m, &d) in mask.data.iter_mut().zip(&self.out) {
            *m = u8::from(d > 0.0);
        }
        Ok(())
    }

    /// The last frame's logit difference (class 1 - class 0) at input resolution.
    pub fn logit_diff(&self) -> &[f32] {
        &self.out
    }

    fn forward(&mut self, pixels: &[u8], bytes_per_pixel: usize) {
        let path = self.path;
        self.stem
            .run_rgb(pixels, bytes_per_pixel, &self.lut, &mut self.stem_out);
        let (sh, sw) = self.stem.out_hw();
        // Pooling first: max pooling commutes with the monotone tanh (4x fewer tanh).
        let (x, c) = (&self.stem_out, self.stem_c);
        if self.pixel_major {
            maxpool2_tanh_hwc(x, c, sh, sw, &mut self.pool_row, &mut self.streams[0]);
        } else {
            maxpool2_image(x, c, sh, sw, &mut self.streams[0]);
            tanh_in_place(&mut self.streams[0]);
        }
        for (i, b) in self.blocks.iter_mut().enumerate() {
            let (prev, next) = self.streams.split_at_mut(i + 1);
            b.run(path, &prev[i], &mut next[0]);
        }
        let (c, fh, fw) = self.feat;
        let plane = fh * fw;
        let last = &self.streams[self.blocks.len()];
        if self.pixel_major {
            // A pixel-major concat `[h, w, cat_c]`: the features are copied pixel by
            // pixel, the PSP levels are upsampled pixel-major into place, and the binary
            // fuse packs it with contiguous reads.
            let cat_c = self.concat.len() / plane;
            for (dst, src) in self
                .concat
                .chunks_exact_mut(cat_c)
                .zip(last.chunks_exact(c))
            {
                dst[..c].copy_from_slice(src);
            }
            let mut ch = c;
            for level in &mut self.psp {
                let (b, acc) = (level.bins, &mut self.pool_acc);
                adaptive_avg_pool_hwc(last, c, fh, fw, b, &mut level.pooled, acc);
                level.stage.run(path, &level.pooled, &mut level.out);
                tanh_in_place(&mut level.out);
                let lc = level.out.len() / (b * b);
                transpose(&level.out, lc, b * b, &mut level.out_hwc);
                level
                    .up
                    .pixels_hwc(&level.out_hwc, lc, &mut self.concat, cat_c, ch);
                ch += lc;
            }
            self.fuse.run_hwc(path, &self.concat, &mut self.fused);
        } else {
            self.concat[..c * plane].copy_from_slice(last);
            let mut off = c * plane;
            for level in &mut self.psp {
                adaptive_avg_pool_image(last, c, fh, fw, level.bins, &mut level.pooled);
                level.stage.run(path, &level.pooled, &mut level.out);
                tanh_in_place(&mut level.out);
                for src in level.out.chunks(level.bins * level.bins) {
                    let dst = &mut self.concat[off..off + plane];
                    level.up.plane_with(src, &mut self.up_rows, dst);
                    off += plane;
                }
            }
            self.fuse.run(path, &self.concat, &mut self.fused);
        }
        tanh_in_place(&mut self.fused);
        self.head.run(&self.fused, &mut self.logits);
        for (i, d) in self.diff.iter_mut().enumerate() {
            *d = self.logits[plane + i] - self.logits[i];
        }
        self.up
            .plane_with(&self.diff, &mut self.up_rows, &mut self.out);
    }
}
