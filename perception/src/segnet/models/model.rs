//! [`Model`]: one of the architectures with its [`ParamStore`], and the input
//! normalisation shared by training and inference.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::super::error::{Result, SegnetError};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;
use super::config::{Arch, ModelConfig};
use super::{deeplab, edrsnet, fcn, irdc, irdc_net, segnet, unpool_segnet};
use crate::mask::Mask;

#[derive(Clone, Debug)]
enum Net {
    Seg(segnet::SegNet),
    Irdc(irdc::IrdcNet),
    Unpool(unpool_segnet::UnpoolSegNet),
    Fcn(Box<fcn::Fcn>),
    Paper(Box<irdc_net::IrdcNetPaper>),
    Deeplab(Box<deeplab::DeepLabV3Plus>),
    Edrsnet(Box<edrsnet::Edrsnet>),
}

/// A network with its parameters.
#[derive(Clone, Debug)]
pub struct Model {
    /// What it is.
    pub config: ModelConfig,
    /// All parameters and running statistics.
    pub params: ParamStore,
    net: Net,
}

/// Per-channel normalisation of input pixels: `(v / 255 - 0.5) / 0.25`.
pub fn normalize_value(v: u8) -> f32 {
    (f32::from(v) / 255.0 - 0.5) * 4.0
}

/// Interleaved RGB (`h * w * 3` bytes, row-major) into planar `[3, h, w]` floats.
pub fn normalize_rgb(rgb: &[u8], width: usize, height: usize, out: &mut [f32]) {
    let plane = width * height;
    for (i, px) in rgb.chunks_exact(3).take(plane).enumerate() {
        for c in 0..3 {
            out[c * plane + i] = normalize_value(px[c]);
        }
    }
}

impl Model {
    /// A freshly initialised model; weights drawn from ChaCha8 seeded with `seed`.
    pub fn new(config: ModelConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut ps = ParamStore::default();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let net = match config.arch {
            Arch::BinarySegnet => Net::Seg(segnet::SegNet::new(
                &mut ps,
                &mut rng,
                config.width,
                config.binary_encoder,
                true,
            )),
            Arch::RealSegnet => Net::Seg(segnet::SegNet::new(
                &mut ps,
                &mut rng,
                config.width,
                false,
                false,
            )),
            Arch::Irdc => Net::Irdc(irdc::IrdcNet::new(&mut ps, &mut rng, config.width)),
            Arch::Segnet => Net::Unpool(unpool_segnet::UnpoolSegNet::new(
                &mut ps,
                &mut rng,
                config.width,
            )),
            Arch::Fcn32s => Net::Fcn(Box::new(fcn::Fcn::new(
                &mut ps,
                &mut rng,
                config.width,
                fcn::Variant::Fcn32s,
            ))),
            Arch::Fcn16s => Net::Fcn(Box::new(fcn::Fcn::new(
                &mut ps,
                &mut rng,
                config.width,
                fcn::Variant::Fcn16s,
            ))),
            Arch::Fcn8s => Net::Fcn(Box::new(fcn::Fcn::new(
                &mut ps,
                &mut rng,
                config.width,
                fcn::Variant::Fcn8s,
            ))),
            Arch::IrdcNet => Net::Paper(Box::new(irdc_net::IrdcNetPaper::new(
                &mut ps,
                &mut rng,
                config.width,
            ))),
            Arch::DeeplabV3Plus => Net::Deeplab(Box::new(deeplab::DeepLabV3Plus::new(
                &mut ps,
                &mut rng,
                config.width,
            ))),
            Arch::Edrsnet => Net::Edrsnet(Box::new(edrsnet::Edrsnet::new(
                &mut ps,
                &mut rng,
                config.width,
            ))),
        };
        Ok(Self {
            config,
            params: ps,
            net,
        })
    }

    /// Forward pass on normalised images `[n, 3, h, w]`; `train` uses batch statistics and
    /// caches activations for [`Model::backward`].
    pub fn forward(&mut self, x: &Tensor, train: bool) -> Tensor {
        match &mut self.net {
            Net::Seg(n) => n.forward(&mut self.params, x, train),
            Net::Irdc(n) => n.forward(&mut self.params, x, train),
            Net::Unpool(n) => n.forward(&mut self.params, x, train),
            Net::Fcn(n) => n.forward(&mut self.params, x, train),
            Net::Paper(n) => n.forward(&mut self.params, x, train),
            Net::Deeplab(n) => n.forward(&mut self.params, x, train),
            Net::Edrsnet(n) => n.forward(&mut self.params, x, train),
        }
    }

    /// Backward pass from the gradient of the logits; adds into the parameters' gradients.
    pub fn backward(&mut self, dlogits: &Tensor) {
        match &mut self.net {
            Net::Seg(n) => n.backward(&mut self.params, dlogits),
            Net::Irdc(n) => n.backward(&mut self.params, dlogits),
            Net::Unpool(n) => n.backward(&mut self.params, dlogits),
            Net::Fcn(n) => n.backward(&mut self.params, dlogits),
            Net::Paper(n) => n.backward(&mut self.params, dlogits),
            Net::Deeplab(n) => n.backward(&mut self.params, dlogits),
            Net::Edrsnet(n) => n.backward(&mut self.params, dlogits, None),
        }
    }

    /// The auxiliary edge head's `[n, 2, h, w]` logits (not-edge, edge) from the last
    /// training forward pass: `Some` only for [`Arch::Edrsnet`] after
    /// `forward(x, true)`.
    pub fn edge_logits(&self) -> Option<&Tensor> {
        match &self.net {
            Net::Edrsnet(n) => n.edge_logits(),
            Net::Seg(_)
            | Net::Irdc(_)
            | Net::Unpool(_)
            | Net::Fcn(_)
            | Net::Paper(_)
            | Net::Deeplab(_) => None,
        }
    }

    /// [`Model::backward`] with the gradient of the edge logits too ([`Model::edge_logits`]).
    /// Fails for a model without an edge head, when the last pass was not a training pass,
    /// or when `dedge` does not have the edge logits' shape.
    pub fn backward_with_edge(&mut self, dlogits: &Tensor, dedge: &Tensor) -> Result<()> {
        let Net::Edrsnet(n) = &mut self.net else {
            return Err(SegnetError::Config(format!(
                "{} has no edge head",
                self.config.arch.name()
            )));
        };
        let Some(edge) = n.edge_logits() else {
            return Err(SegnetError::Config(
                "edge gradient without a training forward pass".into(),
            ));
        };
        if edge.shape() != dedge.shape() {
            return Err(SegnetError::Config(format!(
                "edge gradient shape {:?}, edge logits {:?}",
                dedge.shape(),
                edge.shape()
            )));
        }
        n.backward(&mut self.params, dlogits, Some(dedge));
        Ok(())
    }

    /// The Binary-SegNet structure, for the inference engine (`None` for the others,
    /// which run through [`Model::forward`]).
    pub fn segnet(&self) -> Option<&segnet::SegNet> {
        match &self.net {
            Net::Seg(n) => Some(n),
            Net::Irdc(_)
            | Net::Unpool(_)
            | Net::Fcn(_)
            | Net::Paper(_)
            | Net::Deeplab(_)
            | Net::Edrsnet(_) => None,
        }
    }

    /// The EDRSNet structure (`None` for the others), e.g. for
    /// [`Edrsnet::last_forward_macs`](edrsnet::Edrsnet::last_forward_macs).
    pub fn edrsnet(&self) -> Option<&edrsnet::Edrsnet> {
        match &self.net {
            Net::Edrsnet(n) => Some(n),
            Net::Seg(_)
            | Net::Irdc(_)
            | Net::Unpool(_)
            | Net::Fcn(_)
            | Net::Paper(_)
            | Net::Deeplab(_) => None,
        }
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.params.trainable_count()
    }

    /// Segments one RGB frame (eval mode, allocating): class 1 where logit 1 > logit 0.
    pub fn predict(&mut self, rgb: &[u8], width: u32, height: u32, mask: &mut Mask) -> Result<()> {
        let (w, h) = (width as usize, height as usize);
        if w == 0 || h == 0 {
            return Err(SegnetError::Dataset(format!(
                "rgb frame {width}x{height} is empty"
            )));
        }
        if rgb.len() != w * h * 3 {
            return Err(SegnetError::Dataset(format!(
                "rgb frame {width}x{height} needs {} bytes, got {}",
                w * h * 3,
                rgb.len()
            )));
        }
        let mut x = Tensor::zeros(1, 3, h, w);
        normalize_rgb(rgb, w, h, &mut x.data);
        let logits = self.forward(&x, false);
        mask.resize(width, height);
        let plane = w * h;
        for (i, m) in mask.data.iter_mut().enumerate() {
            *m = u8::from(logits.data[plane + i] > logits.data[i]);
        }
        Ok(())
    }
}
