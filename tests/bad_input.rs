//! Input that used to crash `run` or pass `check` and then fail or misbehave in `run`:
//! each is now refused by `check` (and so by `run`) with `FILE:LINE:COL: FIELD: MESSAGE`.

use std::path::{Path, PathBuf};
use std::process::Command;

const MINIMAL: &str = include_str!("data/scenarios/minimal.ron");

/// A fresh folder for one test's files.
fn case_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("bad_input/{name}"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// `MINIMAL` with `from` replaced by `to` (once).
fn variant(from: &str, to: &str) -> String {
    assert!(MINIMAL.contains(from), "fixture lacks {from:?}");
    MINIMAL.replacen(from, to, 1)
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines()
        .position(|l| l.contains(needle))
        .map(|i| i + 1)
        .expect("needle in source")
}

/// Runs `roboloop check` on `path`; returns its exit code and stderr.
fn check(path: &Path) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_roboloop"))
        .arg("check")
        .arg(path)
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `check` refuses `src` (written as `dir/case.ron`) with one error at the line holding
/// `needle` that contains `message`.
fn refused_at(dir: &Path, src: &str, needle: &str, message: &str) {
    let path = dir.join("case.ron");
    std::fs::write(&path, src).expect("write");
    let (code, stderr) = check(&path);
    assert_eq!(code, 2, "check accepted it: {stderr}");
    let prefix = format!("{}:{}:", path.display(), line_of(src, needle));
    assert!(
        stderr
            .lines()
            .any(|l| l.starts_with(&prefix) && l.contains(message)),
        "no line starts with {prefix} and contains {message:?}:\n{stderr}"
    );
}

#[test]
fn deep_nesting_is_refused_with_a_location_not_a_stack_overflow() {
    let dir = case_dir("nesting");
    let path = dir.join("case.ron");
    std::fs::write(&path, "(".repeat(35_000)).expect("write");
    let out_dir = dir.join("out");
    for sub in ["check", "run"] {
        let mut command = Command::new(env!("CARGO_BIN_EXE_roboloop"));
        command.arg(sub).arg(&path);
        if sub == "run" {
            command.arg("--out").arg(&out_dir);
        }
        let out = command.output().expect("runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            matches!(out.status.code(), Some(1 | 2)),
            "{sub}: {:?} {stderr}",
            out.status
        );
        assert!(
            stderr.contains(&format!(
                "{}:1:65: nested more than 64 levels deep",
                path.display()
            )),
            "{sub}: {stderr}"
        );
    }
}

#[test]
fn huge_files_are_refused_before_they_are_read() {
    let dir = case_dir("huge");
    let path = dir.join("case.ron");
    let mut src = MINIMAL.to_string();
    src.push_str(&format!("// {}\n", "x".repeat(5 << 20)));
    std::fs::write(&path, src).expect("write");
    let (code, stderr) = check(&path);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("a scenario is at most 4194304 bytes"),
        "{stderr}"
    );
}

#[test]
fn coordinates_beyond_what_f32_physics_resolves_are_refused() {
    let dir = case_dir("coordinates");
    // 2^64 m made parry panic inside `run`.
    let src = variant(
        "position_m: (0.0, 1.0, 0.1)",
        "position_m: (0.0, 18446744073709551616, 0.1)",
    );
    refused_at(
        &dir,
        &src,
        "18446744073709551616",
        "world.obstacles[0].position_m[1]: 1.8446744073709552e19 m is beyond the 100000 m",
    );
    let src = variant(
        "position_m: (0.0, 1.0, 0.1)",
        "position_m: (0.0, 1e308, 0.1)",
    );
    refused_at(&dir, &src, "1e308", "world.obstacles[0].position_m[1]:");
}

#[test]
fn non_finite_and_out_of_range_physics_settings_are_refused() {
    let dir = case_dir("physics");
    for (value, message) in [
        (
            "NaN",
            "physics.static_contact_hz: NaN is not a finite number",
        ),
        (
            "inf",
            "physics.static_contact_hz: inf is not a finite number",
        ),
        ("-30.0", "physics.static_contact_hz: -30 must be positive"),
    ] {
        let src = variant(
            "solver_iterations: 8)",
            &format!("solver_iterations: 8, static_contact_hz: {value})"),
        );
        refused_at(&dir, &src, "static_contact_hz", message);
    }
    // A light, defaulted everywhere else.
    let src = variant(
        "duration_secs: 10.0,",
        "duration_secs: 10.0,\n    lights: (ambient: (0.3, NaN, 0.3)),",
    );
    refused_at(
        &dir,
        &src,
        "ambient",
        "lights.ambient[1]: NaN is not a finite number",
    );
}

#[test]
fn tiny_steps_and_long_runs_are_bounded() {
    let dir = case_dir("steps");
    let dt = "dt_secs: 0.004166666666666667";
    refused_at(
        &dir,
        &variant(dt, "dt_secs: 1e-300"),
        "dt_secs",
        "physics.dt_secs: 1e-300 is too small to be meant",
    );
    refused_at(
        &dir,
        &variant(dt, "dt_secs: 1e-9"),
        "dt_secs",
        "physics.dt_secs: 1e-9 is out of range [1e-5, 0.1] s",
    );
    // At 1e-5 s a 30 Hz camera does not divide the 100 kHz physics rate.
    refused_at(
        &dir,
        &variant(dt, "dt_secs: 0.00001"),
        "fov_deg",
        "robots[0].sensors.camera.rate_hz: 30 Hz is not an integer divisor of the physics rate 100000 Hz",
    );
    refused_at(
        &dir,
        &variant("duration_secs: 10.0", "duration_secs: 1e9"),
        "duration_secs",
        "steps; a run is at most 1e8 steps",
    );
    refused_at(
        &dir,
        &variant(
            "duration_secs: 10.0,",
            "duration_secs: 100000.0, output: (trace_rate_hz: 60.0),",
        ),
        "duration_secs",
        "trace rows; a trace is at most 2e6 rows",
    );
}

#[test]
fn a_defaulted_parent_still_gets_a_location() {
    let dir = case_dir("defaulted");
    // `output` is not written: its error is placed at the document's start.
    let src = variant("dt_secs: 0.004166666666666667", "dt_secs: 0.003");
    let path = dir.join("case.ron");
    std::fs::write(&path, &src).expect("write");
    let (code, stderr) = check(&path);
    assert_eq!(code, 2);
    for line in stderr.lines() {
        let rest = line
            .strip_prefix(&*path.to_string_lossy())
            .expect("names the file");
        let mut parts = rest.split(':');
        assert_eq!(parts.next(), Some(""));
        assert!(
            parts.next().is_some_and(|l| l.parse::<usize>().is_ok()),
            "{line}"
        );
    }
}

/// A valid model's bytes: (header length, header JSON, data).
fn model_parts() -> (serde_json::Map<String, serde_json::Value>, Vec<u8>) {
    let bytes = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/floor_binary_segnet.safetensors"),
    )
    .expect("shipped model");
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).expect("header");
    (
        header.as_object().expect("an object").clone(),
        bytes[8 + n..].to_vec(),
    )
}

fn assemble(header: &serde_json::Map<String, serde_json::Value>, data: &[u8]) -> Vec<u8> {
    let h = serde_json::to_vec(header).expect("json");
    let mut out = (h.len() as u64).to_le_bytes().to_vec();
    out.extend(h);
    out.extend(data);
    out
}

/// The name of the first tensor in the header (not `__metadata__`).
fn first_tensor(header: &serde_json::Map<String, serde_json::Value>) -> String {
    header
        .keys()
        .find(|k| *k != "__metadata__")
        .expect("a tensor")
        .clone()
}

#[test]
fn broken_model_files_are_refused_by_check_at_the_line_that_names_them() {
    let dir = case_dir("models");
    let (header, data) = model_parts();
    let good = assemble(&header, &data);
    let mut variants: Vec<(&str, Vec<u8>)> = vec![
        ("empty", Vec::new()),
        ("seven bytes", good[..7].to_vec()),
        ("truncated", good[..good.len() / 2].to_vec()),
        (
            "random bytes",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
                .collect(),
        ),
        ("huge header length", {
            let mut b = good.clone();
            b[..8].copy_from_slice(&(1u64 << 60).to_le_bytes());
            b
        }),
        ("header past the end", {
            let mut b = good.clone();
            b[..8].copy_from_slice(&(good.len() as u64 + 10).to_le_bytes());
            b
        }),
        ("header not JSON", {
            let mut b = good.clone();
            b[8..16].copy_from_slice(b"garbage!");
            b
        }),
    ];
    let name = first_tensor(&header);
    let edit = |f: &dyn Fn(&mut serde_json::Map<String, serde_json::Value>)| {
        let mut h = header.clone();
        f(&mut h);
        assemble(&h, &data)
    };
    variants.push((
        "bad offsets",
        edit(&|h| h[&name]["data_offsets"][1] = serde_json::json!(u32::MAX)),
    ));
    variants.push((
        "wrong shape",
        edit(&|h| h[&name]["shape"] = serde_json::json!([1, 1, 1, 1])),
    ));
    variants.push((
        "wrong dtype",
        edit(&|h| h[&name]["dtype"] = serde_json::json!("F16")),
    ));
    variants.push((
        "missing tensor",
        edit(&|h| {
            h.remove(&name);
        }),
    ));
    variants.push((
        "unknown architecture",
        edit(&|h| h["__metadata__"]["arch"] = serde_json::json!("resnet")),
    ));
    variants.push((
        "width unlike its tensors",
        edit(&|h| h["__metadata__"]["width"] = serde_json::json!("8")),
    ));
    variants.push(("NaN weights", {
        let mut b = good.clone();
        let start = b.len() - data.len(); // header length, header, then data
        let offset = header[&name]["data_offsets"][0]
            .as_u64()
            .expect("an offset") as usize;
        b[start + offset..start + offset + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        b
    }));
    let src = variant(
        "controller: GoToGoal(rate_hz: 60.0),",
        "controller: GoToGoal(rate_hz: 60.0),\n            perception: Model(path: \"model.safetensors\"),",
    );
    assert_eq!(variants.len(), 14);
    for (what, bytes) in variants {
        std::fs::write(dir.join("model.safetensors"), &bytes).expect("write model");
        let path = dir.join("case.ron");
        std::fs::write(&path, &src).expect("write");
        let (code, stderr) = check(&path);
        assert_eq!(code, 2, "{what}: check accepted it: {stderr}");
        let prefix = format!("{}:{}:", path.display(), line_of(&src, "model.safetensors"));
        assert!(
            stderr.starts_with(&prefix)
                && stderr.contains("robots[0].perception.path: segmentation model"),
            "{what}: {stderr}"
        );
    }
    // The good bytes pass.
    std::fs::write(dir.join("model.safetensors"), &good).expect("write model");
    let (code, stderr) = check(&dir.join("case.ron"));
    assert_eq!(code, 0, "{stderr}");
}

#[test]
fn broken_meshes_are_refused_by_check_at_the_line_that_names_them() {
    let dir = case_dir("meshes");
    let src = variant(
        "shape: Box(half_extents_m: (0.1, 0.1, 0.1)),",
        "shape: Mesh(path: \"m.obj\"),",
    );
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    for (what, text) in [
        ("empty", String::new()),
        ("random", "\u{1}\u{7f}garbage 1 2 zz\n".repeat(20)),
        ("truncated", "v 0 0 0\nv 1 0".to_string()),
        ("face past the vertices", format!("{tri}f 1 2 9\n")),
        (
            "zero area",
            "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n".to_string(),
        ),
        ("huge coordinate", format!("{tri}v 1e30 0 0\nf 1 2 4\n")),
        ("NaN coordinate", format!("{tri}v NaN 0 0\nf 1 2 4\n")),
    ] {
        std::fs::write(dir.join("m.obj"), text).expect("write mesh");
        let path = dir.join("case.ron");
        std::fs::write(&path, &src).expect("write");
        let (code, stderr) = check(&path);
        assert_eq!(code, 2, "{what}: check accepted it: {stderr}");
        let prefix = format!("{}:{}:", path.display(), line_of(&src, "m.obj"));
        assert!(
            stderr.starts_with(&prefix) && stderr.contains("world.obstacles[0].shape.path:"),
            "{what}: {stderr}"
        );
    }
    std::fs::write(dir.join("m.obj"), format!("{tri}f 1 2 3\n")).expect("write mesh");
    let (code, stderr) = check(&dir.join("case.ron"));
    assert_eq!(code, 0, "{stderr}");
}
