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
use roboloop_perception::segnet::io::file_kind;
use roboloop_perception::segnet::{Arch, Engine, FoldedNet, Model as SegModel, ModelConfig};
use sha2::{Digest, Sha256};

use crate::error::Error;

/// A trained model file, parsed once and shared by every run that names it.
#[derive(Debug)]
pub struct LoadedModel {
    /// The file it came from.
    pub path: PathBuf,
    /// SHA-256 of the file's bytes (the cache key; also written into reports).
    pub sha256: String,
    /// The architecture.
    pub config: ModelConfig,
    /// The parameter count of the trained model (of the model a folded file came from).
    pub parameters: usize,
    /// What runs it.
    pub network: Network,
}

/// How a loaded model runs.
#[derive(Debug)]
pub enum Network {
    /// The folded, bit-packed engine (Binary-SegNet and its twin), from a model file or a
    /// deployable folded file.
    Folded(Box<FoldedNet>),
    /// The training graph in eval mode (the IRDC baseline).
    Graph(Box<SegModel>),
}

impl LoadedModel {
    /// The folded network, when the engine runs this model.
    pub fn folded(&self) -> Option<&FoldedNet> {
        match &self.network {
            Network::Folded(f) => Some(f),
            Network::Graph(_) => None,
        }
    }
}

/// Models already parsed in this process, by content hash.
static CACHE: Mutex<BTreeMap<String, Arc<LoadedModel>>> = Mutex::new(BTreeMap::new());

/// Loads `path` (a model file, or a folded file from `roboloop export`), or returns the
/// copy this process already parsed from identical bytes.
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
    let err = |source| Error::Model {
        path: path.to_path_buf(),
        source,
    };
    let folded_file = file_kind(&bytes).is_ok_and(|k| k == "folded");
    let (config, parameters, network) = if folded_file {
        let (net, parameters) = FoldedNet::from_safetensors(&bytes).map_err(err)?;
        (net.config, parameters, Network::Folded(Box::new(net)))
    } else {
        let net = SegModel::from_safetensors(&bytes, None).map_err(err)?;
        let (config, parameters) = (net.config, net.parameter_count());
        let network = match net.config.arch {
            Arch::Irdc
            | Arch::Segnet
            | Arch::Fcn32s
            | Arch::Fcn16s
            | Arch::Fcn8s
            | Arch::IrdcNet
            | Arch::DeeplabV3Plus
            | Arch::Edrsnet => Network::Graph(Box::new(net)),
            Arch::BinarySegnet | Arch::RealSegnet => {
                Network::Folded(Box::new(FoldedNet::from_model(&net).map_err(err)?))
            }
        };
        (config, parameters, network)
    };
    let loaded = Arc::new(LoadedModel {
        path: path.to_path_buf(),
        sha256: sha256.clone(),
        config,
        parameters,
        network,
    });
    cache.insert(sha256, Arc::clone(&loaded));
    Ok(loaded)
}

/// One robot's segmenter, with its buffers.
pub struct Segmenter {
    runner: Runner,
    rgb: Vec<u8>,
    path: PathBuf,
    threshold_logit: f32,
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
        let runner = match &model.network {
            Network::Folded(folded) => Runner::Engine(Box::new(
                Engine::new(
                    folded,
                    width,
                    height,
                    roboloop_perception::segnet::KernelPath::detect(),
                )
                .map_err(err)?,
            )),
            Network::Graph(net) => Runner::Graph(net.clone()),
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
            threshold_logit: 0.0,
        })
    }

    /// The same segmenter with a decision threshold on the logit difference: a pixel is
    /// positive where it exceeds `threshold_logit` (0: the argmax). The engine only (the
    /// scenario refuses a threshold for a graph-run model).
    pub fn with_threshold(mut self, threshold_logit: f32) -> Self {
        self.threshold_logit = threshold_logit;
        self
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
            Runner::Engine(e) => e.segment_rgba(rgba, width, height, mask).map(|()| {
                if self.threshold_logit != 0.0 {
                    let t = self.threshold_logit;
                    for (m, &d) in mask.data.iter_mut().zip(e.logit_diff()) {
                        *m = u8::from(d > t);
                    }
                }
            }),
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
