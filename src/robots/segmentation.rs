//! Learned segmentation in the loop: model files loaded once per process and shared
//! read-only, and the per-robot segmenter that turns a rendered colour frame into a mask.
//!
//! Binary-SegNet and its real-valued twin run on the folded, bit-packed [`Engine`]
//! (XNOR-popcount for the binary layers), which allocates nothing per frame once built.
//! The IRDC-like baseline has no folded engine; it runs through the training graph in eval
//! mode.
//!
//! Determinism: the engine's output is bit-identical on every kernel path (tested in
//! `perception`), so a run with a model in the loop is as repeatable as one on labels.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use roboloop_perception::Mask;
use roboloop_perception::segnet::{Arch, Engine, FoldedNet, Model as SegModel};
use sha2::{Digest, Sha256};

use crate::error::Error;

/// A trained model file, parsed once and shared by every run that names it.
#[derive(Debug)]
pub struct LoadedModel {
    /// The file it came from.
    pub path: PathBuf,
    /// SHA-256 of the file's bytes (the cache key; also written into reports).
    pub sha256: String,
    /// The network (for the IRDC baseline, which runs through the graph).
    pub net: SegModel,
    /// The folded network for the engine (Binary-SegNet and its twin).
    pub folded: Option<FoldedNet>,
}

/// Models already parsed in this process, by content hash.
static CACHE: Mutex<BTreeMap<String, Arc<LoadedModel>>> = Mutex::new(BTreeMap::new());

/// Loads `path`, or returns the copy this process already parsed from identical bytes.
pub fn load_shared(path: &Path) -> Result<Arc<LoadedModel>, Error> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let sha256 = format!("{:x}", Sha256::digest(&bytes));
    let mut cache = CACHE.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(m) = cache.get(&sha256) {
        return Ok(Arc::clone(m));
    }
    let net = SegModel::from_safetensors(&bytes, None).map_err(|e| Error::Model {
        path: path.to_path_buf(),
        source: e,
    })?;
    let folded = match net.config.arch {
        Arch::Irdc => None,
        Arch::BinarySegnet | Arch::RealSegnet => {
            Some(FoldedNet::from_model(&net).map_err(|e| Error::Model {
                path: path.to_path_buf(),
                source: e,
            })?)
        }
    };
    let loaded = Arc::new(LoadedModel {
        path: path.to_path_buf(),
        sha256: sha256.clone(),
        net,
        folded,
    });
    cache.insert(sha256, Arc::clone(&loaded));
    Ok(loaded)
}

/// One robot's segmenter, with its buffers.
pub struct Segmenter {
    runner: Runner,
    rgb: Vec<u8>,
    path: PathBuf,
}

enum Runner {
    Engine(Box<Engine>),
    Graph(Box<SegModel>),
}

impl Segmenter {
    /// A segmenter for `width x height` frames.
    pub fn new(model: &LoadedModel, width: u32, height: u32) -> Result<Self, Error> {
        let err = |source| Error::Model {
            path: model.path.clone(),
            source,
        };
        let runner = match &model.folded {
            Some(folded) => Runner::Engine(Box::new(
                Engine::new(
                    folded,
                    width,
                    height,
                    roboloop_perception::segnet::KernelPath::detect(),
                )
                .map_err(err)?,
            )),
            None => Runner::Graph(Box::new(model.net.clone())),
        };
        // Only the training graph needs the frame as RGB; the engine reads RGBA.
        let rgb_bytes = match runner {
            Runner::Engine(_) => 0,
            Runner::Graph(_) => width as usize * height as usize * 3,
        };
        Ok(Self {
            runner,
            rgb: Vec::with_capacity(rgb_bytes),
            path: model.path.clone(),
        })
    }

    /// Segments an RGBA frame into `mask` (1 = the task's positive class).
    pub fn segment(
        &mut self,
        rgba: &[u8],
        width: u32,
        height: u32,
        mask: &mut Mask,
    ) -> Result<(), Error> {
        let result = match &mut self.runner {
            // The engine reads RGBA as it is.
            Runner::Engine(e) => e.segment_rgba(rgba, width, height, mask),
            Runner::Graph(m) => {
                self.rgb.clear();
                for px in rgba.chunks_exact(4) {
                    self.rgb.extend_from_slice(&px[..3]);
                }
                m.predict(&self.rgb, width, height, mask)
            }
        };
        result.map_err(|source| Error::Model {
            path: self.path.clone(),
            source,
        })
    }
}
