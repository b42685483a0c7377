//! Reading a dataset back: `manifest.json` and every pair it lists.

use std::path::Path;

use roboloop_perception::Mask;
use roboloop_perception::segnet::{Dataset, Sample};

use super::{MANIFEST_VERSION, Manifest, io};
use crate::error::Error;

/// A dataset read back from disk, with the indices of its validation pairs.
pub struct LoadedDataset {
    /// The pairs, in manifest order.
    pub data: Dataset,
    /// Indices of the `val` pairs.
    pub validation: Vec<usize>,
    /// The manifest.
    pub manifest: Manifest,
}

impl LoadedDataset {
    /// Adds `other`'s pairs after this one's (its manifest entries keep paths relative to
    /// its own folder). Fails when the frame sizes differ.
    pub fn append(
        &mut self,
        other: LoadedDataset,
    ) -> Result<(), roboloop_perception::segnet::SegnetError> {
        let offset = self.data.samples.len();
        let mut samples = std::mem::take(&mut self.data.samples);
        samples.extend(other.data.samples);
        self.data = Dataset::new(self.data.width, self.data.height, samples)?;
        self.validation
            .extend(other.validation.into_iter().map(|i| i + offset));
        self.manifest.frames.extend(other.manifest.frames);
        Ok(())
    }
}

/// Reads `dir/manifest.json` and every pair it lists.
pub fn load(dir: &Path) -> Result<LoadedDataset, Error> {
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let manifest: Manifest = serde_json::from_str(&text).map_err(|e| Error::Io {
        path: path.clone(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
    })?;
    if manifest.version != MANIFEST_VERSION {
        return Err(Error::Unsupported(format!(
            "{}: manifest version {} (this build reads {MANIFEST_VERSION})",
            path.display(),
            manifest.version
        )));
    }
    let (w, h) = (manifest.width, manifest.height);
    let mut samples = Vec::with_capacity(manifest.frames.len());
    let mut validation = Vec::new();
    for (i, e) in manifest.frames.iter().enumerate() {
        let rgb = read_png(&dir.join(&e.image), w, h)?.into_rgb8().into_raw();
        let lab = read_png(&dir.join(&e.label), w, h)?.into_luma8().into_raw();
        let label = Mask::from_data(w, h, lab.iter().map(|&v| u8::from(v > 127)).collect())?;
        samples.push(Sample { rgb, label });
        if e.split == "val" {
            validation.push(i);
        }
    }
    let data = Dataset::new(w, h, samples).map_err(|source| Error::Model {
        path: path.clone(),
        source,
    })?;
    Ok(LoadedDataset {
        data,
        validation,
        manifest,
    })
}

fn read_png(path: &Path, w: u32, h: u32) -> Result<image::DynamicImage, Error> {
    let img = image::open(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
    })?;
    if (img.width(), img.height()) != (w, h) {
        return Err(Error::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "{}x{} image, the manifest says {w}x{h}",
                    img.width(),
                    img.height()
                ),
            ),
        });
    }
    Ok(img)
}
