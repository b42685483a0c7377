//! `roboloop run --record` writes an MCAP file with Foxglove's schemas; read it back with
//! the mcap crate and check its channels and message counts.

use std::collections::BTreeMap;
use std::path::Path;

use roboloop_sim::render::BackendChoice;

/// Per topic: schema name and message count; and each topic's first message.
type Channels = (
    BTreeMap<String, (String, usize)>,
    Vec<(String, serde_json::Value)>,
);

fn read(path: &Path) -> Channels {
    let bytes = std::fs::read(path).expect("mcap file");
    let mut topics: BTreeMap<String, (String, usize)> = BTreeMap::new();
    let mut first = Vec::new();
    for message in mcap::MessageStream::new(&bytes).expect("valid mcap") {
        let m = message.expect("message");
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let entry = topics.entry(m.channel.topic.clone()).or_insert((schema, 0));
        entry.1 += 1;
        if entry.1 == 1 {
            let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json message");
            first.push((m.channel.topic.clone(), v));
        }
    }
    (topics, first)
}

#[test]
fn a_recording_has_every_channel_with_its_schema_and_count() {
    let scene = Path::new("scenes/mr_scenario2.ron");
    let src = std::fs::read_to_string(scene)
        .expect("scene")
        .replace("duration_secs: 60.0", "duration_secs: 1.0");
    let scenario = roboloop::scenario::parse_str(&src, scene).expect("valid");
    let model = roboloop::engine::model::compile(scenario, scene).expect("compiles");
    let dir = std::env::temp_dir().join(format!("roboloop-mcap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let report = roboloop::run_to_dir(&model, BackendChoice::Gl, &dir, Some(Default::default()))
        .expect("runs");
    let (topics, first) = read(&dir.join("run.mcap"));
    let count = |t: &str| topics.get(t).map_or(0, |e| e.1);
    let schema = |t: &str| topics.get(t).map(|e| e.0.clone()).unwrap_or_default();
    // 240 steps at 240 Hz: trace rows every 4 steps (60 Hz), camera frames every 8 (30 Hz).
    assert_eq!(count("/tf"), 60);
    assert_eq!(schema("/tf"), "foxglove.FrameTransforms");
    let frames = report.metrics["camera_frames"] as usize;
    assert_eq!(frames, 30);
    assert_eq!(count("/rover/camera/colour"), frames);
    assert_eq!(count("/rover/camera/mask"), frames);
    assert_eq!(schema("/rover/camera/colour"), "foxglove.CompressedImage");
    assert_eq!(count("/rover/path"), 60);
    assert_eq!(schema("/rover/path"), "foxglove.PosesInFrame");
    assert_eq!(count("/rover/command"), 60);
    assert_eq!(count("/rover/metrics"), 60);
    let tf = &first.iter().find(|(t, _)| t == "/tf").expect("tf").1;
    assert_eq!(tf["transforms"][0]["child_frame_id"], "rover");
    let image = &first
        .iter()
        .find(|(t, _)| t == "/rover/camera/colour")
        .expect("image")
        .1;
    assert_eq!(image["format"], "png");
    assert!(image["data"].as_str().is_some_and(|d| d.len() > 100));
}
