//! Models and checkpoints as safetensors files.
//!
//! Every tensor is F32 under its parameter name (`enc.s2.b0.conv1.weight`, batch-norm
//! `running_mean` / `running_var` included). The header metadata says what the file is:
//! `format = roboloop-segnet`, `version` ([`FORMAT_VERSION`]), `kind` (`model` or
//! `checkpoint`, or `folded`: the deployable bit-packed engine parameters, see
//! [`FoldedNet::to_safetensors`]), `arch`, `width`, `binary_encoder`; a checkpoint adds `epochs_done`,
//! `adam_step`, `adam_lr`, `history` and the Adam moments as `adam.m.NAME` / `adam.v.NAME`.
//!
//! Loading rebuilds the architecture the metadata names, then checks that the file holds
//! exactly its tensors with exactly its shapes, and reports the first difference by name
//! ([`SegnetError::ShapeMismatch`], [`SegnetError::MissingTensor`], ...). A caller that
//! expects a particular architecture passes it and gets
//! [`SegnetError::ArchitectureMismatch`] otherwise.

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use super::adam::Adam;
use super::engine::fold::{FoldedKind, FoldedNet};
use super::error::{Result, SegnetError};
use super::models::{Arch, Model, ModelConfig};
use super::train::{Checkpoint, EpochStats};
use crate::metrics::Confusion;

/// The file-format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
const FORMAT: &str = "roboloop-segnet";

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn header(config: &ModelConfig, kind: &str) -> HashMap<String, String> {
    HashMap::from([
        ("format".to_owned(), FORMAT.to_owned()),
        ("version".to_owned(), FORMAT_VERSION.to_string()),
        ("kind".to_owned(), kind.to_owned()),
        ("arch".to_owned(), config.arch.name().to_owned()),
        ("width".to_owned(), config.width.to_string()),
        (
            "binary_encoder".to_owned(),
            config.binary_encoder.to_string(),
        ),
    ])
}

fn serialize(
    tensors: Vec<(String, Vec<usize>, Vec<u8>)>,
    meta: HashMap<String, String>,
) -> Result<Vec<u8>> {
    let views = tensors
        .iter()
        .map(|(n, s, b)| Ok((n.clone(), TensorView::new(Dtype::F32, s.clone(), b)?)))
        .collect::<Result<Vec<_>>>()?;
    Ok(safetensors::serialize(views, Some(meta))?)
}

fn meta_value<'a>(meta: &'a HashMap<String, String>, key: &'static str) -> Result<&'a str> {
    meta.get(key)
        .map(String::as_str)
        .ok_or(SegnetError::MissingMetadata { key })
}

fn parse<T: std::str::FromStr>(meta: &HashMap<String, String>, key: &'static str) -> Result<T> {
    let v = meta_value(meta, key)?;
    v.parse().map_err(|_| SegnetError::BadMetadata {
        key,
        value: v.to_owned(),
    })
}

/// Reads and checks the header: format, version, kind; returns the architecture.
fn read_header(meta: &HashMap<String, String>, kind: &str) -> Result<ModelConfig> {
    let format = meta_value(meta, "format")?;
    if format != FORMAT {
        return Err(SegnetError::ArchitectureMismatch {
            field: "format",
            expected: FORMAT.into(),
            found: format.into(),
        });
    }
    let version = meta_value(meta, "version")?;
    if version != FORMAT_VERSION.to_string() {
        return Err(SegnetError::Version {
            expected: FORMAT_VERSION,
            found: version.into(),
        });
    }
    let found_kind = meta_value(meta, "kind")?;
    if found_kind != kind {
        return Err(SegnetError::ArchitectureMismatch {
            field: "kind",
            expected: kind.into(),
            found: found_kind.into(),
        });
    }
    let arch_name = meta_value(meta, "arch")?;
    let arch = Arch::from_name(arch_name).ok_or(SegnetError::BadMetadata {
        key: "arch",
        value: arch_name.into(),
    })?;
    let config = ModelConfig {
        arch,
        width: parse(meta, "width")?,
        binary_encoder: parse(meta, "binary_encoder")?,
    };
    config.validate()?;
    Ok(config)
}

fn check_expected(found: &ModelConfig, expected: Option<&ModelConfig>) -> Result<()> {
    let Some(e) = expected else { return Ok(()) };
    let fields = [
        (
            "arch",
            e.arch.name().to_string(),
            found.arch.name().to_string(),
        ),
        ("width", e.width.to_string(), found.width.to_string()),
        (
            "binary_encoder",
            e.binary_encoder.to_string(),
            found.binary_encoder.to_string(),
        ),
    ];
    for (field, expected, found) in fields {
        if expected != found {
            return Err(SegnetError::ArchitectureMismatch {
                field,
                expected,
                found,
            });
        }
    }
    Ok(())
}

/// Tensor `name` of `st`, checked to have `dtype` and `shape`.
fn checked_view<'a>(
    st: &'a SafeTensors<'_>,
    name: &str,
    dtype: Dtype,
    shape: &[usize],
) -> Result<TensorView<'a>> {
    let view = st
        .tensor(name)
        .map_err(|_| SegnetError::MissingTensor { name: name.into() })?;
    if view.dtype() != dtype {
        return Err(SegnetError::Dtype {
            name: name.into(),
            found: format!("{:?}", view.dtype()),
        });
    }
    if view.shape() != shape {
        return Err(SegnetError::ShapeMismatch {
            name: name.into(),
            expected: shape.to_vec(),
            found: view.shape().to_vec(),
        });
    }
    Ok(view)
}

fn read_f32(st: &SafeTensors<'_>, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
    let view = checked_view(st, name, Dtype::F32, shape)?;
    let values: Vec<f32> = view
        .data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let count = values.iter().filter(|v| !v.is_finite()).count();
    if count > 0 {
        return Err(SegnetError::NonFinite {
            name: name.into(),
            count,
        });
    }
    Ok(values)
}

/// Fills `model`'s parameters from `st`, also returning the names the file has beyond them.
fn read_params(model: &mut Model, st: &SafeTensors<'_>) -> Result<()> {
    for p in &mut model.params.params {
        p.data = read_f32(st, &p.name, &p.shape)?;
    }
    Ok(())
}

fn reject_unexpected(st: &SafeTensors<'_>, known: impl Fn(&str) -> bool) -> Result<()> {
    let mut names = st.names();
    names.sort_unstable();
    match names.into_iter().find(|n| !known(n)) {
        Some(n) => Err(SegnetError::UnexpectedTensor { name: n.into() }),
        None => Ok(()),
    }
}

fn split_header(bytes: &[u8]) -> Result<(SafeTensors<'_>, HashMap<String, String>)> {
    let (_, metadata) = SafeTensors::read_metadata(bytes)?;
    let meta = metadata.metadata().clone().unwrap_or_default();
    Ok((SafeTensors::deserialize(bytes)?, meta))
}

fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| SegnetError::Io {
        path: path.to_owned(),
        source,
    })
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|source| SegnetError::Io {
        path: path.to_owned(),
        source,
    })
}

impl Model {
    /// The model as safetensors bytes.
    pub fn to_safetensors(&self) -> Result<Vec<u8>> {
        let tensors = self
            .params
            .params
            .iter()
            .map(|p| (p.name.clone(), p.shape.clone(), f32_bytes(&p.data)))
            .collect();
        serialize(tensors, header(&self.config, "model"))
    }

    /// A model from safetensors bytes; with `expected`, fails unless the file holds that
    /// architecture.
    pub fn from_safetensors(bytes: &[u8], expected: Option<&ModelConfig>) -> Result<Self> {
        let (st, meta) = split_header(bytes)?;
        let config = read_header(&meta, "model")?;
        check_expected(&config, expected)?;
        let mut model = Model::new(config, 0)?;
        read_params(&mut model, &st)?;
        reject_unexpected(&st, |n| model.params.find(n).is_some())?;
        Ok(model)
    }

    /// Writes [`Model::to_safetensors`] to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        write_file(path, &self.to_safetensors()?)
    }

    /// Reads a model file (see [`Model::from_safetensors`]).
    pub fn load(path: &Path, expected: Option<&ModelConfig>) -> Result<Self> {
        Self::from_safetensors(&read_file(path)?, expected)
    }
}

fn history_to_string(h: &[EpochStats]) -> String {
    h.iter()
        .map(|s| {
            let c = &s.val;
            format!(
                "{}:{}:{}:{}:{}:{}",
                s.epoch,
                s.train_loss.to_bits(),
                c.true_positive,
                c.false_positive,
                c.false_negative,
                c.true_negative
            )
        })
        .collect::<Vec<_>>()
        .join(";")
}

fn history_from_string(s: &str) -> Option<Vec<EpochStats>> {
    if s.is_empty() {
        return Some(Vec::new());
    }
    s.split(';')
        .map(|e| {
            let f: Vec<u64> = e
                .split(':')
                .map(|x| x.parse().ok())
                .collect::<Option<_>>()?;
            let [epoch, loss, tp, fp, fneg, tn] = f.as_slice().try_into().ok()?;
            Some(EpochStats {
                epoch: epoch as usize,
                train_loss: f32::from_bits(loss as u32),
                val: Confusion {
                    true_positive: tp,
                    false_positive: fp,
                    false_negative: fneg,
                    true_negative: tn,
                },
            })
        })
        .collect()
}

impl Checkpoint {
    /// The checkpoint as safetensors bytes (weights, statistics, Adam state).
    pub fn to_safetensors(&self) -> Result<Vec<u8>> {
        let mut tensors = Vec::new();
        for (i, p) in self.model.params.params.iter().enumerate() {
            tensors.push((p.name.clone(), p.shape.clone(), f32_bytes(&p.data)));
            if p.trainable {
                tensors.push((
                    format!("adam.m.{}", p.name),
                    p.shape.clone(),
                    f32_bytes(&self.adam.m[i]),
                ));
                tensors.push((
                    format!("adam.v.{}", p.name),
                    p.shape.clone(),
                    f32_bytes(&self.adam.v[i]),
                ));
            }
        }
        let mut meta = header(&self.model.config, "checkpoint");
        meta.insert("epochs_done".into(), self.epochs_done.to_string());
        meta.insert("adam_step".into(), self.adam.step.to_string());
        meta.insert("adam_lr".into(), self.adam.lr.to_bits().to_string());
        meta.insert("history".into(), history_to_string(&self.history));
        serialize(tensors, meta)
    }

    /// A checkpoint from safetensors bytes.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self> {
        let (st, meta) = split_header(bytes)?;
        let config = read_header(&meta, "checkpoint")?;
        let mut model = Model::new(config, 0)?;
        read_params(&mut model, &st)?;
        let lr_bits: u32 = parse(&meta, "adam_lr")?;
        let mut adam = Adam::new(&model.params, f32::from_bits(lr_bits));
        adam.step = parse(&meta, "adam_step")?;
        for (i, p) in model.params.params.iter().enumerate() {
            if p.trainable {
                adam.m[i] = read_f32(&st, &format!("adam.m.{}", p.name), &p.shape)?;
                adam.v[i] = read_f32(&st, &format!("adam.v.{}", p.name), &p.shape)?;
            }
        }
        reject_unexpected(&st, |n| {
            let base = n
                .strip_prefix("adam.m.")
                .or_else(|| n.strip_prefix("adam.v."))
                .unwrap_or(n);
            model.params.find(base).is_some()
        })?;
        let history_text = meta_value(&meta, "history")?;
        let history = history_from_string(history_text).ok_or(SegnetError::BadMetadata {
            key: "history",
            value: history_text.into(),
        })?;
        Ok(Self {
            model,
            adam,
            epochs_done: parse(&meta, "epochs_done")?,
            history,
        })
    }

    /// Writes [`Checkpoint::to_safetensors`] to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        write_file(path, &self.to_safetensors()?)
    }

    /// Reads a checkpoint file.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_safetensors(&read_file(path)?)
    }
}

/// The deployable file of a folded Binary-SegNet (or twin): `kind = folded`.
///
/// Per convolution (`stem`, `blocks.I.conv1`, `blocks.I.conv2`, `blocks.I.down`, `psp.I`,
/// `fuse`, `head`): a binary one stores its weight signs bit-packed as `NAME.signs` (U8,
/// bit `i % 8` of byte `i / 8` is weight `i`, 1 for +1) and its folded batch norm as
/// `NAME.scale` and `NAME.bias` (F32 per output channel, from which the engine derives
/// its integer sign thresholds); a real one stores `NAME.weight` and `NAME.bias` (F32,
/// batch norm folded in). The metadata adds `parameters`, the parameter count of the
/// model it was folded from. The layer geometry is not stored: it is the architecture's,
/// rebuilt from `arch`, `width` and `binary_encoder`, and every tensor is checked against
/// it on loading. A width-16 Binary-SegNet is about 125 KB (its f32 model file 3.5 MB),
/// and loads to the very folded parameters, so the engine's logits are bit-identical.
impl FoldedNet {
    /// The folded network as safetensors bytes; `parameters` is the source model's
    /// parameter count (reported by `roboloop eval`).
    pub fn to_safetensors(&self, parameters: usize) -> Result<Vec<u8>> {
        let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
        for (name, conv) in self.named_convs() {
            match &conv.kind {
                FoldedKind::Binary { signs, scale, bias } => {
                    let mut bits = vec![0u8; signs.len().div_ceil(8)];
                    for (i, &s) in signs.iter().enumerate() {
                        if s > 0 {
                            bits[i / 8] |= 1 << (i % 8);
                        }
                    }
                    tensors.push((format!("{name}.signs"), Dtype::U8, vec![bits.len()], bits));
                    tensors.push((
                        format!("{name}.scale"),
                        Dtype::F32,
                        vec![scale.len()],
                        f32_bytes(scale),
                    ));
                    tensors.push((
                        format!("{name}.bias"),
                        Dtype::F32,
                        vec![bias.len()],
                        f32_bytes(bias),
                    ));
                }
                FoldedKind::Real { weight, bias } => {
                    tensors.push((
                        format!("{name}.weight"),
                        Dtype::F32,
                        vec![weight.len()],
                        f32_bytes(weight),
                    ));
                    tensors.push((
                        format!("{name}.bias"),
                        Dtype::F32,
                        vec![bias.len()],
                        f32_bytes(bias),
                    ));
                }
            }
        }
        let mut meta = header(&self.config, "folded");
        meta.insert("parameters".into(), parameters.to_string());
        let views = tensors
            .iter()
            .map(|(n, d, s, b)| Ok((n.clone(), TensorView::new(*d, s.clone(), b)?)))
            .collect::<Result<Vec<_>>>()?;
        Ok(safetensors::serialize(views, Some(meta))?)
    }

    /// A folded network from the bytes [`FoldedNet::to_safetensors`] wrote, with the
    /// source model's parameter count.
    pub fn from_safetensors(bytes: &[u8]) -> Result<(Self, usize)> {
        let (st, meta) = split_header(bytes)?;
        let config = read_header(&meta, "folded")?;
        let parameters = parse(&meta, "parameters")?;
        // The architecture's own layout, whose values the file replaces.
        let mut net = FoldedNet::from_model(&Model::new(config, 0)?)?;
        let mut known = Vec::new();
        for (name, conv) in net.named_convs_mut() {
            let cout = conv.cout;
            match &mut conv.kind {
                FoldedKind::Binary { signs, scale, bias } => {
                    let n = signs.len();
                    let bits = read_u8(&st, &format!("{name}.signs"), &[n.div_ceil(8)])?;
                    for (i, s) in signs.iter_mut().enumerate() {
                        *s = if bits[i / 8] >> (i % 8) & 1 == 1 {
                            1
                        } else {
                            -1
                        };
                    }
                    *scale = read_f32(&st, &format!("{name}.scale"), &[cout])?;
                    *bias = read_f32(&st, &format!("{name}.bias"), &[cout])?;
                    known.extend([
                        format!("{name}.signs"),
                        format!("{name}.scale"),
                        format!("{name}.bias"),
                    ]);
                }
                FoldedKind::Real { weight, bias } => {
                    *weight = read_f32(&st, &format!("{name}.weight"), &[weight.len()])?;
                    *bias = read_f32(&st, &format!("{name}.bias"), &[cout])?;
                    known.extend([format!("{name}.weight"), format!("{name}.bias")]);
                }
            }
        }
        reject_unexpected(&st, |n| known.iter().any(|k| k == n))?;
        Ok((net, parameters))
    }

    /// Writes [`FoldedNet::to_safetensors`] to `path`.
    pub fn save(&self, path: &Path, parameters: usize) -> Result<()> {
        write_file(path, &self.to_safetensors(parameters)?)
    }
}

/// What a roboloop safetensors file holds: its `kind` (`model`, `checkpoint`, `folded`).
pub fn file_kind(bytes: &[u8]) -> Result<String> {
    let (_, meta) = split_header(bytes)?;
    Ok(meta_value(&meta, "kind")?.to_owned())
}

fn read_u8(st: &SafeTensors<'_>, name: &str, shape: &[usize]) -> Result<Vec<u8>> {
    Ok(checked_view(st, name, Dtype::U8, shape)?.data().to_vec())
}
