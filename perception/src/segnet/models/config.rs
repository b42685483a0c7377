//! Which architecture, at which width: [`Arch`] and [`ModelConfig`].

use super::super::error::{Result, SegnetError};

/// Which network.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Arch {
    /// Binary-SegNet: ResNet18-topology encoder + binary PSP decoder.
    BinarySegnet,
    /// Binary-SegNet's real-valued twin.
    RealSegnet,
    /// IRDC-Net-like MobileNetV2 + FCN baseline.
    Irdc,
    /// SegNet: VGG encoder, decoder upsampling by max-unpooling with the encoder's
    /// pooling indices.
    Segnet,
    /// FCN-32s: VGG encoder, stride-32 scores upsampled 32x.
    Fcn32s,
    /// FCN-16s: FCN-32s plus pool4's scores (stride 16).
    Fcn16s,
    /// FCN-8s: FCN-16s plus pool3's scores (stride 8).
    Fcn8s,
    /// IRDC-Net as published: MobileNetV2's 17 inverted residual blocks and 1280
    /// features, FCN-16s-style decoder with learnt (transposed-convolution) upsampling.
    IrdcNet,
    /// DeepLabv3+-lite: MobileNetV2 at output stride 16 (atrous last stages), ASPP, the
    /// v3+ decoder with stride-4 low-level features.
    DeeplabV3Plus,
    /// EDRSNet: a dual-branch (context and edge) real-time road segmentation network
    /// with an auxiliary edge head in training.
    Edrsnet,
}

impl Arch {
    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Arch::BinarySegnet => "binary_segnet",
            Arch::RealSegnet => "real_segnet",
            Arch::Irdc => "irdc",
            Arch::Segnet => "segnet",
            Arch::Fcn32s => "fcn32s",
            Arch::Fcn16s => "fcn16s",
            Arch::Fcn8s => "fcn8s",
            Arch::IrdcNet => "irdc_net",
            Arch::DeeplabV3Plus => "deeplabv3plus",
            Arch::Edrsnet => "edrsnet",
        }
    }

    /// Every architecture, in declaration order.
    pub const ALL: [Arch; 10] = [
        Arch::BinarySegnet,
        Arch::RealSegnet,
        Arch::Irdc,
        Arch::Segnet,
        Arch::Fcn32s,
        Arch::Fcn16s,
        Arch::Fcn8s,
        Arch::IrdcNet,
        Arch::DeeplabV3Plus,
        Arch::Edrsnet,
    ];

    /// Parses [`Arch::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// Architecture and size of a model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelConfig {
    /// Which network.
    pub arch: Arch,
    /// Base width in channels (ResNet18 uses 64; 16 fits the 2 ms CPU budget).
    pub width: usize,
    /// Binary convolutions in the encoder too (only for [`Arch::BinarySegnet`]).
    pub binary_encoder: bool,
}

impl ModelConfig {
    /// Binary-SegNet with a binary encoder and decoder.
    pub fn binary_segnet(width: usize) -> Self {
        Self {
            arch: Arch::BinarySegnet,
            width,
            binary_encoder: true,
        }
    }

    /// The real-valued twin of [`ModelConfig::binary_segnet`].
    pub fn real_segnet(width: usize) -> Self {
        Self {
            arch: Arch::RealSegnet,
            width,
            binary_encoder: false,
        }
    }

    /// The IRDC-Net-like baseline.
    pub fn irdc(width: usize) -> Self {
        Self {
            arch: Arch::Irdc,
            width,
            binary_encoder: false,
        }
    }

    /// SegNet with max-unpooling.
    pub fn segnet(width: usize) -> Self {
        Self {
            arch: Arch::Segnet,
            width,
            binary_encoder: false,
        }
    }

    /// FCN-32s.
    pub fn fcn32s(width: usize) -> Self {
        Self {
            arch: Arch::Fcn32s,
            width,
            binary_encoder: false,
        }
    }

    /// FCN-16s.
    pub fn fcn16s(width: usize) -> Self {
        Self {
            arch: Arch::Fcn16s,
            width,
            binary_encoder: false,
        }
    }

    /// FCN-8s.
    pub fn fcn8s(width: usize) -> Self {
        Self {
            arch: Arch::Fcn8s,
            width,
            binary_encoder: false,
        }
    }

    /// IRDC-Net as published.
    pub fn irdc_net(width: usize) -> Self {
        Self {
            arch: Arch::IrdcNet,
            width,
            binary_encoder: false,
        }
    }

    /// DeepLabv3+-lite.
    pub fn deeplabv3plus(width: usize) -> Self {
        Self {
            arch: Arch::DeeplabV3Plus,
            width,
            binary_encoder: false,
        }
    }

    /// EDRSNet.
    pub fn edrsnet(width: usize) -> Self {
        Self {
            arch: Arch::Edrsnet,
            width,
            binary_encoder: false,
        }
    }

    /// `arch` at `width` with its default options (a binary encoder for
    /// [`Arch::BinarySegnet`], as [`ModelConfig::binary_segnet`]).
    pub fn for_arch(arch: Arch, width: usize) -> Self {
        match arch {
            Arch::BinarySegnet => Self::binary_segnet(width),
            Arch::RealSegnet => Self::real_segnet(width),
            Arch::Irdc => Self::irdc(width),
            Arch::Segnet => Self::segnet(width),
            Arch::Fcn32s => Self::fcn32s(width),
            Arch::Fcn16s => Self::fcn16s(width),
            Arch::Fcn8s => Self::fcn8s(width),
            Arch::IrdcNet => Self::irdc_net(width),
            Arch::DeeplabV3Plus => Self::deeplabv3plus(width),
            Arch::Edrsnet => Self::edrsnet(width),
        }
    }

    /// Fails on a zero width or a binary encoder outside Binary-SegNet.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.width > 512 {
            return Err(SegnetError::Config(format!(
                "width {} is outside 1..=512",
                self.width
            )));
        }
        if self.binary_encoder && self.arch != Arch::BinarySegnet {
            return Err(SegnetError::Config(format!(
                "binary_encoder needs arch binary_segnet, not {}",
                self.arch.name()
            )));
        }
        Ok(())
    }
}
