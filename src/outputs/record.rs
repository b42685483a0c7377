//! `--record`: one MCAP file per run, with Foxglove's well-known JSON schemas, so it opens
//! in Foxglove Studio (3D panel: `/tf` and the planned paths; image panels: each camera's
//! colour and mask; plots: commands and metrics).
//!
//! Channels (all JSON-encoded, `jsonschema` schemas):
//! - `/tf` (`foxglove.FrameTransforms`): `world -> <robot>` for every robot (the arm's
//!   flange), at the trace rate.
//! - `/<robot>/camera/colour`, `/<robot>/camera/mask` (`foxglove.CompressedImage`, PNG):
//!   each camera frame and the mask the loop used (the model's, or the labels').
//! - `/<robot>/path` (`foxglove.PosesInFrame`): the wheeled robot's global path, at the
//!   trace rate.
//! - `/<robot>/command` (`roboloop.Command`): the commanded velocity, the quadrotor's
//!   motor commands, or the arm's joint targets, at the trace rate.
//! - `/<robot>/metrics` (`roboloop.Metrics`): running metrics, at the trace rate.
//!
//! Log times are simulated time in nanoseconds, so a recording is as deterministic as the
//! run (the file also holds no wall-clock field).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use mcap::records::MessageHeader;
use serde_json::json;

use crate::each_kind;
use crate::engine::model::Model;
use crate::engine::rig::SensorRig;
use crate::engine::state::RunState;
use crate::error::Error;
use crate::robots::{CameraOutput, Robot};

const TIME: &str =
    r#"{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}}"#;

fn frame_transforms_schema() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransforms","type":"object","properties":{{"transforms":{{"type":"array","items":{{"type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{{"type":"object","properties":{{"x":{{"type":"number"}},"y":{{"type":"number"}},"z":{{"type":"number"}}}}}},"rotation":{{"type":"object","properties":{{"x":{{"type":"number"}},"y":{{"type":"number"}},"z":{{"type":"number"}},"w":{{"type":"number"}}}}}}}}}}}}}}}}"#
    )
}

fn compressed_image_schema() -> String {
    format!(
        r#"{{"title":"foxglove.CompressedImage","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"data":{{"type":"string","contentEncoding":"base64"}},"format":{{"type":"string"}}}}}}"#
    )
}

fn poses_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PosesInFrame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"poses":{{"type":"array","items":{{"type":"object","properties":{{"position":{{"type":"object"}},"orientation":{{"type":"object"}}}}}}}}}}}}"#
    )
}

const OBJECT_SCHEMA: &str = r#"{"type":"object"}"#;

struct RobotChannels {
    colour: Option<u16>,
    mask: Option<u16>,
    path: Option<u16>,
    command: u16,
    metrics: u16,
}

/// Which recording `--record` writes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RecordFormat {
    /// Foxglove's JSON schemas (this module).
    #[default]
    Foxglove,
    /// ROS 2's profile: `ros2msg` schemas and CDR messages ([`super::ros2`]).
    Ros2,
}

impl std::str::FromStr for RecordFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "foxglove" => Ok(Self::Foxglove),
            "ros2" => Ok(Self::Ros2),
            other => Err(format!(
                "unknown recording format '{other}': foxglove or ros2"
            )),
        }
    }
}

/// Where a run's messages go: a recording in either format, or the live view.
pub enum Recorder {
    /// Foxglove JSON into an MCAP file.
    Foxglove(FoxgloveRecorder<McapSink>),
    /// ROS 2 CDR into an MCAP file.
    Ros2(super::ros2::Ros2Recorder),
    /// Foxglove JSON over Foxglove's WebSocket protocol ([`super::live`]).
    Live(FoxgloveRecorder<super::live::LiveServer>),
}

impl Recorder {
    /// A Foxglove recording at `path`.
    pub fn create(path: &Path, model: &Model) -> Result<Self, Error> {
        Self::create_as(path, model, RecordFormat::Foxglove)
    }

    /// A recording at `path` in `format`.
    pub fn create_as(path: &Path, model: &Model, format: RecordFormat) -> Result<Self, Error> {
        Ok(match format {
            RecordFormat::Foxglove => {
                Self::Foxglove(FoxgloveRecorder::create(McapSink::create(path)?, model)?)
            }
            RecordFormat::Ros2 => Self::Ros2(super::ros2::Ros2Recorder::create(path, model)?),
        })
    }

    /// The live view of `model`, served by `server`.
    pub fn live(server: super::live::LiveServer, model: &Model) -> Result<Self, Error> {
        Ok(Self::Live(FoxgloveRecorder::create(server, model)?))
    }

    /// Records the tick that ran at step `n` (`state` is after it).
    pub fn record(
        &mut self,
        model: &Model,
        state: &RunState,
        rig: Option<&SensorRig>,
        n: u64,
    ) -> Result<(), Error> {
        match self {
            Self::Foxglove(r) => r.record(model, state, rig, n),
            Self::Ros2(r) => r.record(model, state, rig, n),
            Self::Live(r) => r.record(model, state, rig, n),
        }
    }

    /// Writes the summary and closes the file.
    pub fn finish(self) -> Result<(), Error> {
        match self {
            Self::Foxglove(r) => r.finish(),
            Self::Ros2(r) => r.finish(),
            Self::Live(r) => r.finish(),
        }
    }
}

/// Where Foxglove-schema messages go: channels declared first, then messages.
pub trait FoxgloveSink {
    /// Declares a channel `topic` with the JSON schema `schema` named `schema_name`.
    fn channel(&mut self, schema_name: &str, schema: &str, topic: &str) -> Result<u16, Error>;
    /// One JSON message on `channel` at simulated time `t_ns`.
    fn message(&mut self, channel: u16, t_ns: u64, json: &[u8]) -> Result<(), Error>;
    /// The end of the run.
    fn finish(self) -> Result<(), Error>;
}

/// An MCAP file.
pub struct McapSink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    sequence: u32,
    /// Schemas written so far, by name: one record per message type.
    schemas: BTreeMap<String, u16>,
}

impl McapSink {
    /// Creates `path`.
    pub fn create(path: &Path) -> Result<Self, Error> {
        Self::create_with_profile(path, "")
    }

    /// Creates `path` with the header's `profile` (`ros2` for ROS 2 tools).
    pub fn create_with_profile(path: &Path, profile: &str) -> Result<Self, Error> {
        let file = File::create(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .profile(profile)
            .create(BufWriter::new(file))
            .map_err(err(path))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            sequence: 0,
            schemas: BTreeMap::new(),
        })
    }

    /// Declares the schema (`schema_encoding`: `jsonschema`, `ros2msg`; written once per
    /// name) and a channel of `message_encoding` (`json`, `cdr`) on `topic`.
    pub fn add_channel(
        &mut self,
        schema_name: &str,
        schema_encoding: &str,
        schema: &str,
        topic: &str,
        message_encoding: &str,
    ) -> Result<u16, Error> {
        let e = err(&self.path);
        let id = match self.schemas.get(schema_name) {
            Some(id) => *id,
            None => {
                let id = self
                    .writer
                    .add_schema(schema_name, schema_encoding, schema.as_bytes())
                    .map_err(&e)?;
                self.schemas.insert(schema_name.to_string(), id);
                id
            }
        };
        self.writer
            .add_channel(id, topic, message_encoding, &BTreeMap::new())
            .map_err(&e)
    }

    /// One message on `channel`, logged at simulated time `t_ns`.
    pub fn write(&mut self, channel: u16, t_ns: u64, bytes: &[u8]) -> Result<(), Error> {
        self.sequence += 1;
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                bytes,
            )
            .map_err(err(&self.path))
    }

    /// Writes the summary and closes the file.
    pub fn close(mut self) -> Result<(), Error> {
        self.writer.finish().map(|_| ()).map_err(err(&self.path))
    }

    /// The file it writes.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl FoxgloveSink for McapSink {
    fn channel(&mut self, schema_name: &str, schema: &str, topic: &str) -> Result<u16, Error> {
        self.add_channel(schema_name, "jsonschema", schema, topic, "json")
    }

    fn message(&mut self, channel: u16, t_ns: u64, json: &[u8]) -> Result<(), Error> {
        self.write(channel, t_ns, json)
    }

    fn finish(self) -> Result<(), Error> {
        self.close()
    }
}

/// The robots whose camera took a frame since `seen` (frames recorded per robot) was
/// last updated, with their camera output; updates `seen`.
pub(super) fn new_frames<'r>(
    rig: Option<&'r SensorRig>,
    seen: &mut [u64],
) -> Vec<(usize, &'r CameraOutput)> {
    let Some(rig) = rig else {
        return Vec::new();
    };
    rig.scratch
        .iter()
        .zip(seen.iter_mut())
        .enumerate()
        .filter_map(|(i, (x, seen))| {
            let out = x.as_ref()?.camera_output()?;
            (out.frames > *seen).then(|| {
                *seen = out.frames;
                (i, out)
            })
        })
        .collect()
}

/// Writes one run's messages with Foxglove's JSON schemas into a [`FoxgloveSink`].
pub struct FoxgloveRecorder<S: FoxgloveSink> {
    sink: S,
    tf: u16,
    /// Indexed like the model's robots.
    robots: Vec<RobotChannels>,
    /// Camera frames recorded so far, per robot (a new one is recorded when the output
    /// has more).
    frames: Vec<u64>,
    png: Vec<u8>,
}

fn err(path: &Path) -> impl Fn(mcap::McapError) -> Error + '_ {
    move |e| Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    }
}

impl<S: FoxgloveSink> FoxgloveRecorder<S> {
    /// Declares every channel of `model` in `sink`.
    pub fn create(sink: S, model: &Model) -> Result<Self, Error> {
        let channel = |w: &mut S, schema: &str, body: &str, topic: &str| -> Result<u16, Error> {
            w.channel(schema, body, topic)
        };
        let mut writer = sink;
        let tf = channel(
            &mut writer,
            "foxglove.FrameTransforms",
            &frame_transforms_schema(),
            "/tf",
        )?;
        let image = compressed_image_schema();
        // One robot's channels: camera images when it has a camera, a path channel when
        // it plans one, and always commands and metrics.
        let robot =
            |w: &mut S, n: &str, camera: bool, planned: bool| -> Result<RobotChannels, Error> {
                let image_channel = |w: &mut S, what: &str| {
                    channel(
                        w,
                        "foxglove.CompressedImage",
                        &image,
                        &format!("/{n}/camera/{what}"),
                    )
                };
                let (colour, mask) = if camera {
                    (
                        Some(image_channel(w, "colour")?),
                        Some(image_channel(w, "mask")?),
                    )
                } else {
                    (None, None)
                };
                let path = if planned {
                    Some(channel(
                        w,
                        "foxglove.PosesInFrame",
                        &poses_in_frame_schema(),
                        &format!("/{n}/path"),
                    )?)
                } else {
                    None
                };
                Ok(RobotChannels {
                    colour,
                    mask,
                    path,
                    command: channel(
                        w,
                        "roboloop.Command",
                        OBJECT_SCHEMA,
                        &format!("/{n}/command"),
                    )?,
                    metrics: channel(
                        w,
                        "roboloop.Metrics",
                        OBJECT_SCHEMA,
                        &format!("/{n}/metrics"),
                    )?,
                })
            };
        let robots = model
            .robots
            .iter()
            .map(|r| {
                let planned = each_kind!(model r, |m| m.plans_path());
                robot(&mut writer, r.name(), r.camera().is_some(), planned)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            sink: writer,
            tf,
            frames: vec![0; robots.len()],
            robots,
            png: Vec::new(),
        })
    }

    fn write(&mut self, channel: u16, t_ns: u64, value: &serde_json::Value) -> Result<(), Error> {
        let bytes = serde_json::to_vec(value).map_err(|e| Error::Io {
            path: PathBuf::from("(recording)"),
            source: e.into(),
        })?;
        self.sink.message(channel, t_ns, &bytes)
    }

    fn image(
        &mut self,
        channel: Option<u16>,
        t_ns: u64,
        frame_id: &str,
        img: Img<'_>,
    ) -> Result<(), Error> {
        let Img {
            width,
            height,
            data,
            color,
        } = img;
        let Some(channel) = channel else {
            return Ok(());
        };
        self.png.clear();
        let encoder = image::codecs::png::PngEncoder::new(&mut self.png);
        image::ImageEncoder::write_image(encoder, data, width, height, color).map_err(|e| {
            Error::Io {
                path: PathBuf::from("(recording)"),
                source: std::io::Error::other(e),
            }
        })?;
        let value = json!({
            "timestamp": stamp(t_ns),
            "frame_id": frame_id,
            "format": "png",
            "data": base64::engine::general_purpose::STANDARD.encode(&self.png),
        });
        self.write(channel, t_ns, &value)
    }

    fn camera(
        &mut self,
        which: (Option<u16>, Option<u16>),
        t_ns: u64,
        name: &str,
        out: &CameraOutput,
    ) -> Result<(), Error> {
        let f = &out.frame;
        if f.width == 0 {
            return Ok(());
        }
        let rgb = f.color_rgb();
        let frame_id = format!("{name}/camera");
        let (width, height) = (f.width, f.height);
        self.image(
            which.0,
            t_ns,
            &frame_id,
            Img {
                width,
                height,
                data: &rgb,
                color: image::ExtendedColorType::Rgb8,
            },
        )?;
        if out.floor.width == f.width && out.floor.height == f.height {
            let mask: Vec<u8> = out.floor.data.iter().map(|&v| v * 255).collect();
            self.image(
                which.1,
                t_ns,
                &frame_id,
                Img {
                    width,
                    height,
                    data: &mask,
                    color: image::ExtendedColorType::L8,
                },
            )?;
        }
        Ok(())
    }

    /// Records the tick that ran at step `n` (`state` is after it): camera images for the
    /// cameras that fired; transforms, paths, commands and metrics when `n` is a trace step.
    pub fn record(
        &mut self,
        model: &Model,
        state: &RunState,
        rig: Option<&SensorRig>,
        n: u64,
    ) -> Result<(), Error> {
        let t_ns = (n as f64 * model.dt_secs * 1e9).round() as u64;
        for (i, out) in new_frames(rig, &mut self.frames) {
            let ch = (self.robots[i].colour, self.robots[i].mask);
            self.camera(ch, t_ns, model.robots[i].name(), out)?;
        }
        if !n.is_multiple_of(model.trace_period) {
            return Ok(());
        }
        let mut transforms = Vec::new();
        let mut tf = |name: &str, pose: nalgebra::Isometry3<f64>| {
            let (p, q) = (pose.translation.vector, pose.rotation);
            transforms.push(json!({
                "timestamp": stamp(t_ns),
                "parent_frame_id": "world",
                "child_frame_id": name,
                "translation": {"x": p.x, "y": p.y, "z": p.z},
                "rotation": {"x": q.i, "y": q.j, "z": q.k, "w": q.w},
            }));
        };
        for (r, st) in model.robots.iter().zip(&state.robots) {
            let pose = each_kind!(r, st, |m, s| m.body_pose(s, &state.world), else None);
            if let Some(pose) = pose {
                tf(r.name(), pose);
            }
        }
        self.write(self.tf, t_ns, &json!({ "transforms": transforms }))?;
        for (i, (r, st)) in model.robots.iter().zip(&state.robots).enumerate() {
            let ch = &self.robots[i];
            let (command, metrics, path) = (ch.command, ch.metrics, ch.path);
            let (c, m, planned) = each_kind!(r, st, |k, s| (
                k.command_json(s),
                k.metrics_json(s),
                k.planned_path(s).map(<[[f64; 2]]>::to_vec),
            ), else continue);
            self.write(command, t_ns, &c)?;
            self.write(metrics, t_ns, &m)?;
            if let (Some(path), Some(points)) = (path, planned) {
                let poses: Vec<_> = points
                    .iter()
                    .map(|p| {
                        json!({
                            "position": {"x": p[0], "y": p[1], "z": 0.01},
                            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                        })
                    })
                    .collect();
                self.write(
                    path,
                    t_ns,
                    &json!({"timestamp": stamp(t_ns), "frame_id": "world", "poses": poses}),
                )?;
            }
        }
        Ok(())
    }

    /// Ends the recording (an MCAP file's summary; the live view's goodbye).
    pub fn finish(self) -> Result<(), Error> {
        self.sink.finish()
    }
}

/// An image to encode.
struct Img<'a> {
    width: u32,
    height: u32,
    data: &'a [u8],
    color: image::ExtendedColorType,
}

fn stamp(t_ns: u64) -> serde_json::Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}
