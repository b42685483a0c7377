//! The runs of a batch and how a scenario is changed by a `--set` sweep.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::engine::model::{Model, compile};
use crate::error::Error;
use crate::scenario::{self, Scenario, overrides};

/// One axis of a sweep: a field path and the values it takes
/// (`robots[0].sensors.camera.tilt_down_deg=20,30`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepAxis {
    /// Field path, as in error messages; enum variants are skipped like there.
    pub path: String,
    /// The values, as written (numbers, `true`/`false`, or enum variant names).
    pub values: Vec<String>,
}

impl std::str::FromStr for SweepAxis {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (path, values) = s
            .split_once('=')
            .ok_or_else(|| format!("'{s}' is not PATH=V1,V2,..."))?;
        let values: Vec<String> = split_top_level(values)
            .into_iter()
            .map(|v| v.trim().to_string())
            .collect();
        if path.trim().is_empty() || values.iter().any(String::is_empty) {
            return Err(format!("'{s}' is not PATH=V1,V2,..."));
        }
        Ok(Self {
            path: path.trim().to_string(),
            values,
        })
    }
}

/// `values` split at the commas outside brackets, braces and double quotes, so that a
/// JSON value (`{"Model":{"path":"m.safetensors","threshold_logit":1}}`) is one value.
fn split_top_level(values: &str) -> Vec<&str> {
    let mut parts = Vec::new();
    let (mut depth, mut quoted, mut escaped, mut start) = (0i32, false, false, 0);
    for (i, c) in values.char_indices() {
        if quoted {
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, '\\') => escaped = true,
                (false, '"') => quoted = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => quoted = true,
            '{' | '[' | '(' => depth += 1,
            '}' | ']' | ')' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&values[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&values[start..]);
    parts
}

/// A deterministic share of a batch: the runs whose index in canonical order is `index`
/// modulo `count` (`--shard K/N`, K in 0..N).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("'{s}' is not K/N"))?;
        let index: usize = k
            .trim()
            .parse()
            .map_err(|_| format!("'{k}' is not a shard index"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("'{n}' is not a shard count"))?;
        if count == 0 || index >= count {
            return Err(format!("shard {index}/{count}: need 0 <= K < N"));
        }
        Ok(Self { index, count })
    }
}

/// What identifies a run: scenario file, configuration label and seed.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct RunKey {
    /// The scenario file as given.
    pub scenario: String,
    /// `path=value` assignments joined by `;`, empty for the scenario as written.
    pub config: String,
    /// The seed.
    pub seed: u64,
}

/// One configuration of the sweep grid: its label and its assignments.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// `path=value;path=value`.
    pub label: String,
    /// The assignments.
    pub assignments: Vec<(String, String)>,
}

/// Every run of a batch, in canonical order (scenario, configuration, seed).
#[derive(Clone, Debug)]
pub struct BatchPlan {
    /// Scenario files with their loaded scenarios.
    pub scenarios: Vec<(PathBuf, Scenario)>,
    /// The sweep grid (one empty configuration without `--set`).
    pub configs: Vec<Config>,
    /// Seeds, ascending.
    pub seeds: Vec<u64>,
}

impl BatchPlan {
    /// Loads the scenarios and expands the sweep grid.
    pub fn new(
        files: &[PathBuf],
        seeds: std::ops::Range<u64>,
        sweep: &[SweepAxis],
    ) -> Result<Self, Error> {
        let scenarios = files
            .iter()
            .map(|f| scenario::load(f).map(|s| (f.clone(), s)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut configs = vec![Config {
            label: String::new(),
            assignments: Vec::new(),
        }];
        for axis in sweep {
            let mut next = Vec::new();
            for c in &configs {
                for v in &axis.values {
                    let mut assignments = c.assignments.clone();
                    assignments.push((axis.path.clone(), v.clone()));
                    let label = assignments
                        .iter()
                        .map(|(p, v)| format!("{p}={v}"))
                        .collect::<Vec<_>>()
                        .join(";");
                    next.push(Config { label, assignments });
                }
            }
            configs = next;
        }
        Ok(Self {
            scenarios,
            configs,
            seeds: seeds.collect(),
        })
    }

    /// All run keys in canonical order, restricted to `shard`.
    pub fn keys(&self, shard: Option<Shard>) -> Vec<(usize, usize, RunKey)> {
        let mut out = Vec::new();
        let mut index = 0;
        for (si, (path, _)) in self.scenarios.iter().enumerate() {
            for (ci, config) in self.configs.iter().enumerate() {
                for &seed in &self.seeds {
                    let mine = shard.is_none_or(|s| index % s.count == s.index);
                    index += 1;
                    if mine {
                        let key = RunKey {
                            scenario: path.display().to_string(),
                            config: config.label.clone(),
                            seed,
                        };
                        out.push((si, ci, key));
                    }
                }
            }
        }
        out
    }

    /// The compiled model of one run.
    pub fn model(&self, scenario: usize, config: usize, seed: u64) -> Result<Model, Error> {
        let (path, base) = &self.scenarios[scenario];
        let mut s = overrides::apply(base, &self.configs[config].assignments, path)?;
        s.seed = seed;
        compile(s, path)
    }
}

#[cfg(test)]
mod tests {
    use super::SweepAxis;

    #[test]
    fn a_sweep_splits_at_top_level_commas_only() {
        let axis: SweepAxis = r#"robots[0].perception={"Model":{"path":"a,b.safetensors","threshold_logit":1}}, GroundTruth"#
            .parse()
            .expect("parses");
        assert_eq!(
            axis.values,
            [
                r#"{"Model":{"path":"a,b.safetensors","threshold_logit":1}}"#,
                "GroundTruth"
            ]
        );
        let axis: SweepAxis = "x=1,2.5,3".parse().expect("parses");
        assert_eq!(axis.values, ["1", "2.5", "3"]);
        assert!("x=1,,2".parse::<SweepAxis>().is_err());
    }
}
