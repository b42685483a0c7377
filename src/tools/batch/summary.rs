//! Statistics of a batch: per scenario and configuration, the success rate with its Wilson
//! 95 % score interval, and mean, std, min, p50, p95 and max of every metric.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::engine::tick::Outcome;
use crate::tools::batch::results::{RunRecord, latest_per_key};

/// Statistics of one metric over the runs that report it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricStats {
    /// Runs that reported it.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (n - 1), 0 for one run.
    pub std: f64,
    /// Smallest.
    pub min: f64,
    /// Median (linear interpolation between order statistics).
    pub p50: f64,
    /// 95th percentile (linear interpolation).
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

/// One row of the summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroupSummary {
    /// Scenario file.
    pub scenario: String,
    /// Configuration label (`path=value;...`, empty for the scenario as written).
    pub config: String,
    /// Runs.
    pub runs: usize,
    /// Runs whose outcome was success.
    pub successes: usize,
    /// Runs that ended in error.
    pub errors: usize,
    /// `successes / runs`.
    pub success_rate: f64,
    /// Wilson 95 % interval of the success rate, [low, high].
    pub success_rate_ci95: [f64; 2],
    /// Per metric.
    pub metrics: BTreeMap<String, MetricStats>,
}

/// The summary of a batch, rows sorted by (scenario, configuration).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The rows.
    pub groups: Vec<GroupSummary>,
}

/// The Wilson score interval for `k` successes in `n` trials at 95 % (z = 1.959964).
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

fn stats(mut values: Vec<f64>) -> MetricStats {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    MetricStats {
        n,
        mean,
        std: var.sqrt(),
        min: values[0],
        p50: percentile(&values, 0.5),
        p95: percentile(&values, 0.95),
        max: values[n - 1],
    }
}

impl Summary {
    /// The summary of `records`, in the order they were written: a key recorded more than
    /// once counts once, with its last record (a run retried with `--retry-errors`
    /// supersedes its `error` record).
    pub fn of(records: &[RunRecord]) -> Self {
        let mut groups: BTreeMap<(String, String), Vec<&RunRecord>> = BTreeMap::new();
        for r in latest_per_key(records) {
            groups
                .entry((r.key.scenario.clone(), r.key.config.clone()))
                .or_default()
                .push(r);
        }
        let groups = groups
            .into_iter()
            .map(|((scenario, config), runs)| {
                let successes = runs
                    .iter()
                    .filter(|r| r.outcome == Outcome::Success)
                    .count();
                let errors = runs.iter().filter(|r| r.outcome == Outcome::Error).count();
                let mut values: BTreeMap<String, Vec<f64>> = BTreeMap::new();
                for r in &runs {
                    for (k, v) in &r.metrics {
                        if v.is_finite() {
                            values.entry(k.clone()).or_default().push(*v);
                        }
                    }
                }
                GroupSummary {
                    scenario,
                    config,
                    runs: runs.len(),
                    successes,
                    errors,
                    success_rate: successes as f64 / runs.len() as f64,
                    success_rate_ci95: wilson_interval(successes, runs.len()),
                    metrics: values.into_iter().map(|(k, v)| (k, stats(v))).collect(),
                }
            })
            .collect();
        Self { groups }
    }

    /// A plain-text table: one block per row, one line per metric.
    pub fn table(&self) -> String {
        let mut out = String::new();
        for g in &self.groups {
            let config = if g.config.is_empty() {
                "(as written)"
            } else {
                &g.config
            };
            let _ = writeln!(
                out,
                "{} {}: {}/{} success = {:.1} % [95 % CI {:.1}-{:.1} %], {} error(s)",
                g.scenario,
                config,
                g.successes,
                g.runs,
                100.0 * g.success_rate,
                100.0 * g.success_rate_ci95[0],
                100.0 * g.success_rate_ci95[1],
                g.errors
            );
            let _ = writeln!(
                out,
                "  {:<32} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
                "metric", "mean", "std", "min", "p50", "p95", "max"
            );
            for (k, s) in &g.metrics {
                let _ = writeln!(
                    out,
                    "  {k:<32} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.4}",
                    s.mean, s.std, s.min, s.p50, s.p95, s.max
                );
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_known_values() {
        // 8 of 10: the textbook interval is [0.490, 0.943].
        let [lo, hi] = wilson_interval(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        let [lo, hi] = wilson_interval(50, 50);
        assert!(hi == 1.0 && (lo - 0.9287).abs() < 1e-3, "{lo}");
    }

    #[test]
    fn percentiles_interpolate() {
        let s = stats(vec![4.0, 1.0, 3.0, 2.0, 5.0]);
        assert_eq!((s.min, s.p50, s.max), (1.0, 3.0, 5.0));
        assert!((s.p95 - 4.8).abs() < 1e-12);
        assert!((s.std - 2.5f64.sqrt()).abs() < 1e-12);
    }
}
