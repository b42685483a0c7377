//! Folding a trained Binary-SegNet (or its twin) into inference parameters.
//!
//! Input: a [`Model`] of arch `binary_segnet` or `real_segnet`. Output: a [`FoldedNet`]
//! whose convolutions carry their batch norm:
//! - binary: `out_c = scale_c * acc + bias_c`, where `acc` is the integer +-1 dot product
//!   (Binary-SegNet Eq. 4) and `scale_c = gamma_c alpha_c / sqrt(var_c + eps)` absorbs the
//!   XNOR scale `alpha_c`; when only the sign of `out_c` is needed it becomes an integer
//!   threshold on `acc` (see [`super::bits`]).
//! - real: `out_c = sum w'_c x + bias'_c` with `w' = w s_c`, `bias' = s_c b + t_c`.

use super::super::error::{Result, SegnetError};
use super::super::layers::conv::sign;
use super::super::layers::{BatchNorm2d, Conv2d};
use super::super::models::segnet::PSP_BINS;
use super::super::models::{Arch, Model, ModelConfig};
use super::super::param::ParamStore;

/// The parameters of one folded convolution.
#[derive(Clone, Debug, PartialEq)]
pub enum FoldedKind {
    /// Binary: weight signs `[cout, cin, k, k]` (+1 / -1) and the per-channel affine.
    Binary {
        /// +1 or -1 per weight.
        signs: Vec<i8>,
        /// Per output channel: multiplies the integer dot product.
        scale: Vec<f32>,
        /// Per output channel: added after scaling.
        bias: Vec<f32>,
    },
    /// Real-valued: weights `[cout, cin, k, k]` with batch norm folded in, and a bias.
    Real {
        /// Folded weights.
        weight: Vec<f32>,
        /// Folded bias.
        bias: Vec<f32>,
    },
}

/// One convolution ready for inference.
#[derive(Clone, Debug, PartialEq)]
pub struct FoldedConv {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel size.
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Zero padding.
    pub pad: usize,
    /// Weights and affine.
    pub kind: FoldedKind,
}

impl FoldedConv {
    /// Folds `conv` followed by `bn` (if any).
    pub fn fold(conv: &Conv2d, bn: Option<&BatchNorm2d>, ps: &ParamStore) -> Self {
        let (s, t) = match bn {
            Some(bn) => bn.eval_affine(ps),
            None => (vec![1.0; conv.cout], vec![0.0; conv.cout]),
        };
        let w = ps.data(conv.weight);
        let per = w.len() / conv.cout;
        let kind = if conv.binary {
            let alpha: Vec<f32> = w
                .chunks(per)
                .map(|r| r.iter().map(|v| v.abs()).sum::<f32>() / per as f32)
                .collect();
            FoldedKind::Binary {
                signs: w.iter().map(|&v| sign(v) as i8).collect(),
                scale: (0..conv.cout).map(|c| s[c] * alpha[c]).collect(),
                bias: t,
            }
        } else {
            let b = conv.bias.map(|b| ps.data(b).to_vec());
            FoldedKind::Real {
                weight: w.iter().enumerate().map(|(i, &v)| v * s[i / per]).collect(),
                bias: (0..conv.cout)
                    .map(|c| s[c] * b.as_ref().map_or(0.0, |b| b[c]) + t[c])
                    .collect(),
            }
        };
        Self {
            cin: conv.cin,
            cout: conv.cout,
            k: conv.k,
            stride: conv.stride,
            pad: conv.pad,
            kind,
        }
    }

    /// Whether the convolution is binary.
    pub fn is_binary(&self) -> bool {
        matches!(self.kind, FoldedKind::Binary { .. })
    }

    /// Output size for an `h x w` input.
    pub fn out_hw(&self, h: usize, w: usize) -> (usize, usize) {
        (
            (h + 2 * self.pad - self.k) / self.stride + 1,
            (w + 2 * self.pad - self.k) / self.stride + 1,
        )
    }
}

/// One basic block: `y = conv2(tanh(conv1(x))) + shortcut(x)`.
#[derive(Clone, Debug, PartialEq)]
pub struct FoldedBlock {
    /// First convolution (BN folded; followed by tanh).
    pub conv1: FoldedConv,
    /// Second convolution (BN folded; no activation).
    pub conv2: FoldedConv,
    /// Projection shortcut, if any.
    pub down: Option<FoldedConv>,
}

/// Binary-SegNet (or its twin) ready for the engine.
#[derive(Clone, Debug, PartialEq)]
pub struct FoldedNet {
    /// The architecture it came from.
    pub config: ModelConfig,
    /// Stem convolution (real; followed by tanh and 2x2 max pooling).
    pub stem: FoldedConv,
    /// The basic blocks in order.
    pub blocks: Vec<FoldedBlock>,
    /// PSP branches `(bins, 1x1 conv)`, each followed by tanh and upsampling.
    pub psp: Vec<(usize, FoldedConv)>,
    /// 3x3 convolution over the concatenation (followed by tanh).
    pub fuse: FoldedConv,
    /// Classifier (real, with bias).
    pub head: FoldedConv,
}

impl FoldedNet {
    /// Folds a trained model; fails for the IRDC baseline.
    pub fn from_model(model: &Model) -> Result<Self> {
        let net = model.segnet().ok_or_else(|| {
            SegnetError::Engine(format!(
                "the engine runs binary_segnet and real_segnet, not {}",
                model.config.arch.name()
            ))
        })?;
        debug_assert!(model.config.arch != Arch::Irdc);
        let ps = &model.params;
        let blocks = net
            .blocks
            .iter()
            .map(|b| FoldedBlock {
                conv1: FoldedConv::fold(&b.conv1, Some(&b.bn1), ps),
                conv2: FoldedConv::fold(&b.conv2, Some(&b.bn2), ps),
                down: b
                    .down
                    .as_ref()
                    .map(|(c, bn)| FoldedConv::fold(c, Some(bn), ps)),
            })
            .collect();
        let psp = net
            .psp
            .branches
            .iter()
            .zip(PSP_BINS)
            .map(|(br, bins)| (bins, FoldedConv::fold(&br.conv, Some(&br.bn), ps)))
            .collect();
        Ok(Self {
            config: model.config,
            stem: FoldedConv::fold(&net.stem, Some(&net.stem_bn), ps),
            blocks,
            psp,
            fuse: FoldedConv::fold(&net.psp.fuse, Some(&net.psp.fuse_bn), ps),
            head: FoldedConv::fold(&net.head, None, ps),
        })
    }

    /// Every convolution with its name in the deployable file, in order.
    pub fn named_convs(&self) -> Vec<(String, &FoldedConv)> {
        let mut out = vec![("stem".to_string(), &self.stem)];
        for (i, b) in self.blocks.iter().enumerate() {
            out.push((format!("blocks.{i}.conv1"), &b.conv1));
            out.push((format!("blocks.{i}.conv2"), &b.conv2));
            if let Some(d) = &b.down {
                out.push((format!("blocks.{i}.down"), d));
            }
        }
        for (i, (_, c)) in self.psp.iter().enumerate() {
            out.push((format!("psp.{i}"), c));
        }
        out.push(("fuse".to_string(), &self.fuse));
        out.push(("head".to_string(), &self.head));
        out
    }

    /// [`FoldedNet::named_convs`], mutable.
    pub fn named_convs_mut(&mut self) -> Vec<(String, &mut FoldedConv)> {
        let mut out = vec![("stem".to_string(), &mut self.stem)];
        for (i, b) in self.blocks.iter_mut().enumerate() {
            out.push((format!("blocks.{i}.conv1"), &mut b.conv1));
            out.push((format!("blocks.{i}.conv2"), &mut b.conv2));
            if let Some(d) = &mut b.down {
                out.push((format!("blocks.{i}.down"), d));
            }
        }
        for (i, (_, c)) in self.psp.iter_mut().enumerate() {
            out.push((format!("psp.{i}"), c));
        }
        out.push(("fuse".to_string(), &mut self.fuse));
        out.push(("head".to_string(), &mut self.head));
        out
    }

    /// Bytes of the weights as the engine stores them: 1 bit per binary weight, 4 bytes
    /// per real weight, 8 bytes per channel affine.
    pub fn size_bytes(&self) -> usize {
        let conv = |c: &FoldedConv| match &c.kind {
            FoldedKind::Binary { signs, scale, .. } => signs.len().div_ceil(8) + 8 * scale.len(),
            FoldedKind::Real { weight, bias } => 4 * (weight.len() + bias.len()),
        };
        let mut n = conv(&self.stem) + conv(&self.fuse) + conv(&self.head);
        for b in &self.blocks {
            n += conv(&b.conv1) + conv(&b.conv2) + b.down.as_ref().map_or(0, conv);
        }
        n + self.psp.iter().map(|(_, c)| conv(c)).sum::<usize>()
    }
}
