//! The `roboloop` package's modules form layers, and a module uses only its own layer's
//! module and the layers below it, so there is no import circle between them:
//!
//! `error`, `rng` < `scenario` < `robots` < `engine` < `outputs` < `run` < `session` < `tools`
//!
//! (the binary's `cli/` sits above them all). Inside `robots/`, a kind's folder uses the
//! shared `robots` items and never another kind. Test code (`#[cfg(test)]` modules and
//! `tests.rs` files) may reach anywhere. In `roboloop-perception`, the binary engine's
//! SIMD kernels never use the bit-packed layers built on them.

use std::path::{Path, PathBuf};

const LAYERS: [&[&str]; 8] = [
    &["error", "rng"],
    &["scenario"],
    &["robots"],
    &["engine"],
    &["outputs"],
    &["run"],
    &["session"],
    &["tools"],
];

const KINDS: [&str; 3] = ["rover", "quadrotor", "arm"];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable folder").flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The file's text without its test module (everything from `#[cfg(test)]` on).
fn non_test_source(path: &Path) -> String {
    let text = std::fs::read_to_string(path).expect("readable file");
    match text.find("#[cfg(test)]") {
        Some(i) => text[..i].to_string(),
        None => text,
    }
}

/// The top-level modules `src` names after `crate::` (also inside `use crate::{a, b}`).
fn crate_references(src: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in src.match_indices("crate::") {
        let rest = &src[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for item in group[..end].split(',') {
                let name: String = item
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                out.push(name);
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            out.push(name);
        }
    }
    out
}

#[test]
fn modules_use_only_their_own_layer_and_the_ones_below() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut violations = Vec::new();
    for file in &files {
        let relative = file.strip_prefix(&src).expect("under src");
        let parts: Vec<String> = relative
            .iter()
            .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
            .collect();
        let top = parts[0].as_str();
        if matches!(top, "lib" | "main" | "cli") || parts.last().is_some_and(|p| p == "tests") {
            continue;
        }
        let own = layer_of(top).unwrap_or_else(|| panic!("{top}: a module in no layer"));
        let source = non_test_source(file);
        for used in crate_references(&source) {
            match layer_of(&used) {
                Some(layer) if layer < own || used == top => {}
                Some(_) => violations.push(format!("{} uses crate::{used}", relative.display())),
                // Items re-exported at the root (`crate::Error`), or a macro.
                None => {}
            }
        }
        // A kind's folder never reaches into another kind.
        if top == "robots"
            && let Some(kind) = parts.get(1).filter(|k| KINDS.contains(&k.as_str()))
        {
            for other in KINDS.iter().filter(|k| *k != kind) {
                if source.contains(&format!("robots::{other}")) {
                    violations.push(format!("{} uses robots::{other}", relative.display()));
                }
            }
        }
    }
    assert!(
        violations.is_empty(),
        "layer violations:\n{}",
        violations.join("\n")
    );
}

#[test]
fn the_simd_kernels_never_use_the_packed_layers_built_on_them() {
    let simd = Path::new(env!("CARGO_MANIFEST_DIR")).join("perception/src/segnet/engine/simd");
    let mut files = Vec::new();
    rust_files(&simd, &mut files);
    assert!(!files.is_empty(), "the simd folder moved");
    for file in files {
        let source = non_test_source(&file);
        assert!(
            !source.contains("bits::"),
            "{} uses the engine's bits module",
            file.display()
        );
    }
}

#[test]
fn the_reference_parser_sees_grouped_and_plain_uses() {
    let refs = crate_references("use crate::{engine, robots::Robot};\nlet x = crate::tools::y;");
    assert_eq!(refs, ["engine", "robots", "tools"]);
}
