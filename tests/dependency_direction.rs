//! Dependencies point one way: `roboloop-control` and `roboloop-perception` never depend
//! on the physics engine or the renderer (checked on the resolved graph of `cargo tree`).

use std::process::Command;

fn tree(package: &str) -> String {
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "-e",
            "normal,build",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn control_and_perception_know_neither_rapier_nor_wgpu() {
    for package in ["roboloop-control", "roboloop-perception"] {
        let deps = tree(package);
        assert!(
            deps.contains(package),
            "cargo tree output lacks the package itself"
        );
        for banned in [
            "rapier3d ",
            "parry3d ",
            "wgpu ",
            "roboloop-sim ",
            "roboloop-render ",
        ] {
            assert!(
                !deps.lines().any(|l| l.starts_with(banned)),
                "{package} depends on {banned}"
            );
        }
    }
}

#[test]
fn sim_does_depend_on_rapier() {
    // Guards the check above against a cargo tree output format change.
    assert!(
        tree("roboloop-sim")
            .lines()
            .any(|l| l.starts_with("rapier3d "))
    );
}
