//! Every WGSL shader under `src/shaders/` parses and validates through naga without a GPU,
//! and translates to GLSL ES 3.00, the language wgpu's GL backend (Mesa llvmpipe here) runs.
//! A shader edit that would only fail at pipeline creation on some backend fails here first.

use std::path::{Path, PathBuf};

use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};

fn shaders() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/shaders");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("src/shaders exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .collect();
    paths.sort();
    assert!(!paths.is_empty(), "no .wgsl files in {}", dir.display());
    paths
}

fn parse_and_validate(path: &Path) -> (naga::Module, ModuleInfo) {
    let source = std::fs::read_to_string(path).expect("readable shader");
    let module = naga::front::wgsl::parse_str(&source)
        .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&source)));
    // Downlevel capabilities only: what the GL backend can offer.
    let info = Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&source)));
    (module, info)
}

#[test]
fn every_wgsl_shader_validates() {
    for path in shaders() {
        let (module, _) = parse_and_validate(&path);
        assert!(
            !module.entry_points.is_empty(),
            "{} has no entry point",
            path.display()
        );
    }
}

/// Resolves pipeline constants as wgpu does, then writes GLSL ES 3.00 for one entry point.
fn to_glsl(
    module: &naga::Module,
    info: &ModuleInfo,
    ep: &naga::EntryPoint,
    constants: &naga::back::PipelineConstants,
) -> Result<String, String> {
    let (module, info) = naga::back::pipeline_constants::process_overrides(
        module,
        info,
        Some((ep.stage, &ep.name)),
        constants,
    )
    .map_err(|e| e.to_string())?;
    let options = naga::back::glsl::Options {
        version: naga::back::glsl::Version::new_gles(300),
        ..Default::default()
    };
    let pipeline = naga::back::glsl::PipelineOptions {
        shader_stage: ep.stage,
        entry_point: ep.name.clone(),
        multiview: None,
    };
    let mut glsl = String::new();
    naga::back::glsl::Writer::new(
        &mut glsl,
        &module,
        &info,
        &options,
        &pipeline,
        naga::proc::BoundsCheckPolicies::default(),
    )
    .and_then(|mut w| w.write().map(|_| ()))
    .map_err(|e| e.to_string())?;
    Ok(glsl)
}

#[test]
fn every_entry_point_translates_to_glsl_es_300() {
    for path in shaders() {
        let (module, info) = parse_and_validate(&path);
        for ep in &module.entry_points {
            let glsl = to_glsl(&module, &info, ep, &Default::default())
                .unwrap_or_else(|e| panic!("{} {}: {e}", path.display(), ep.name));
            assert!(
                glsl.contains("void main()"),
                "{} {}",
                path.display(),
                ep.name
            );
        }
    }
}

#[test]
fn scene_fragment_shader_translates_for_every_texture() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/shaders/scene.wgsl");
    let (module, info) = parse_and_validate(&path);
    let fs = module
        .entry_points
        .iter()
        .find(|e| e.name == "fs_main")
        .expect("fs_main");
    for texture in roboloop_render::Texture::ALL {
        let mut constants = naga::back::PipelineConstants::default();
        constants.insert("TEXTURE_KIND".into(), f64::from(texture.shader_code()));
        let glsl = to_glsl(&module, &info, fs, &constants)
            .unwrap_or_else(|e| panic!("fs_main with {texture:?}: {e}"));
        assert!(glsl.contains("void main()"));
    }
    // An unknown constant name is rejected, so the renderer's name must be the shader's.
    let mut wrong = naga::back::PipelineConstants::default();
    wrong.insert("TEXTURE_KND".into(), 1.0);
    assert!(to_glsl(&module, &info, fs, &wrong).is_err());
}

#[test]
fn scene_shader_matches_what_the_renderer_binds() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/shaders/scene.wgsl");
    let (module, _) = parse_and_validate(&path);
    let names: Vec<&str> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    assert!(
        names.contains(&"vs_main") && names.contains(&"fs_main"),
        "{names:?}"
    );
    // The embedded copy the renderer compiles is this file.
    let on_disk = std::fs::read_to_string(&path).expect("readable shader");
    assert_eq!(roboloop_render::SCENE_WGSL, on_disk);
    // Three colour outputs: colour, label, depth bits.
    let fs = module
        .entry_points
        .iter()
        .find(|e| e.name == "fs_main")
        .expect("fs_main");
    let ret = fs.function.result.as_ref().expect("fs_main returns");
    match &module.types[ret.ty].inner {
        naga::TypeInner::Struct { members, .. } => assert_eq!(members.len(), 3),
        other => panic!("fs_main returns {other:?}"),
    }
}
