//! The README's sample output is what the current binary prints: the block under
//! `$ roboloop run scenes/mr_go_to_goal.ron` equals a fresh run's output, line for line,
//! but for the wall time and the real-time factor (which vary from run to run).

use std::process::Command;

/// The line with its varying part (`0.20 s wall (37.4x real time)`) blanked.
fn without_wall_time(line: &str) -> String {
    match (line.find(" simulated, "), line.find(" real time)")) {
        (Some(a), Some(b)) if a < b => format!("{}{}", &line[..a], &line[b..]),
        _ => line.to_string(),
    }
}

#[test]
fn the_readme_sample_output_is_the_current_binarys() {
    let readme = std::fs::read_to_string("README.md").expect("README.md");
    let prompt = "$ roboloop run scenes/mr_go_to_goal.ron";
    let block: Vec<&str> = readme
        .lines()
        .skip_while(|l| l.trim() != prompt)
        .skip(1)
        .take_while(|l| !l.starts_with("```"))
        .collect();
    assert!(
        block.len() > 3,
        "README.md has no sample block after `{prompt}`"
    );
    let out = std::env::temp_dir().join(format!("roboloop-readme-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_roboloop"))
        .args([
            "run",
            "scenes/mr_go_to_goal.ron",
            "--backend",
            "gl",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("roboloop run");
    assert!(output.status.success(), "{output:?}");
    let text = String::from_utf8(output.stdout).expect("utf-8");
    let printed: Vec<String> = text.lines().map(without_wall_time).collect();
    let mut sample: Vec<String> = block.iter().map(|l| without_wall_time(l)).collect();
    // The README names the default folder; the run here writes to a temporary one.
    if let (Some(first), Some(mine)) = (sample.first_mut(), printed.first()) {
        let cut = |l: &str| l.split("; wrote ").next().unwrap_or_default().to_string();
        assert_eq!(cut(first), cut(mine), "the README's first line is stale");
        *first = mine.clone();
    }
    assert_eq!(sample, printed, "README.md's sample output is stale");
    let _ = std::fs::remove_dir_all(out);
}
