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
}

impl Arch {
    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Arch::BinarySegnet => "binary_segnet",
            Arch::RealSegnet => "real_segnet",
            Arch::Irdc => "irdc",
        }
    }

    /// Parses [`Arch::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        [Arch::BinarySegnet, Arch::RealSegnet, Arch::Irdc]
            .into_iter()
            .find(|a| a.name() == name)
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
