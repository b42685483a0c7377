//! `roboloop plot DIR`: which figures a folder gets, written into the figure folder as
//! `<stem>.png` and `<stem>.svg`.
//!
//! A run folder (`report.json`, `trace.csv`): per wheeled robot `<robot>_trajectory` and
//! `<robot>_steering`; per quadrotor `<robot>_road` and `<robot>_cross_track`; per arm
//! `<robot>_peg`. A batch folder (`summary.json` or `runs.jsonl`): `success_rate`.

use std::path::{Path, PathBuf};

use crate::engine::model::Model;
use crate::engine::tick::Outcome;
use crate::error::Error;
use crate::robots::rover::{Controller, RoverModel};
use crate::tools::plot::canvas::{PLANNED, REFERENCE, SECONDARY, TRAJECTORY, write_figure};
use crate::tools::plot::inputs::{RunFolder, TraceKind, invalid, read_run, read_summary};
use crate::tools::plot::map::{Goal, RoadMap, RobotMap};
use crate::tools::plot::scene::footprints;
use crate::tools::plot::series::{Level, Panel, Panels, Series, Steering, control_rows};
use crate::tools::plot::success::SuccessRates;

/// What `plot` wrote, and what it could not draw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plotted {
    /// The files written, PNG then SVG of each figure.
    pub files: Vec<PathBuf>,
    /// What was left out of the figures, and why (one line each).
    pub notes: Vec<String>,
}

/// How `plot` treats its inputs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlotOptions {
    /// Draw a batch folder whose `runs.jsonl` has corrupt lines without them (each named
    /// in a note) instead of failing.
    pub skip_corrupt: bool,
}

/// Writes the figures of the run or batch folder `dir` into `out_dir` (created if needed).
pub fn plot(dir: &Path, out_dir: &Path) -> Result<Plotted, Error> {
    plot_with(dir, out_dir, PlotOptions::default())
}

/// [`plot`] with options.
pub fn plot_with(dir: &Path, out_dir: &Path, options: PlotOptions) -> Result<Plotted, Error> {
    if !dir.is_dir() {
        return Err(Error::Io {
            path: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such folder"),
        });
    }
    let is = |f: &str| dir.join(f).is_file();
    let run = is("report.json") || is("trace.csv");
    if !run && !is("summary.json") && !is("runs.jsonl") {
        return Err(Error::Io {
            path: dir.join("report.json"),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "not found: the folder is neither a run's (report.json, trace.csv) nor a \
                 batch's (summary.json, runs.jsonl)",
            ),
        });
    }
    std::fs::create_dir_all(out_dir).map_err(|source| Error::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    if run {
        plot_run(dir, out_dir)
    } else {
        plot_batch(dir, out_dir, options)
    }
}

fn plot_batch(dir: &Path, out_dir: &Path, options: PlotOptions) -> Result<Plotted, Error> {
    let (summary, source, notes) = read_summary(dir, options.skip_corrupt)?;
    let name = source
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let caption = format!("Success rate per scenario and configuration ({name})");
    let files = write_figure(
        &SuccessRates::new(&summary, caption),
        out_dir,
        "success_rate",
    )?;
    Ok(Plotted {
        files: files.into(),
        notes,
    })
}

fn plot_run(dir: &Path, out_dir: &Path) -> Result<Plotted, Error> {
    let run = read_run(dir)?;
    let robots = run.trace.robots();
    if robots.is_empty() {
        return Err(invalid(
            &dir.join("trace.csv"),
            "no robot columns in the header",
        ));
    }
    let mut out = Plotted {
        files: Vec::new(),
        notes: run.notes.clone(),
    };
    for (name, kind) in robots {
        let title = |what: &str| {
            let outcome = run
                .report
                .robots
                .get(&name)
                .map_or(run.report.outcome, |r| r.outcome);
            let outcome = match outcome {
                Outcome::Success => "success",
                Outcome::Failure => "failure",
                Outcome::Error => "error",
            };
            format!(
                "{} seed {}, {name}: {what} ({outcome})",
                run.report.scenario, run.report.seed
            )
        };
        let stem = |what: &str| format!("{name}_{what}");
        match kind {
            TraceKind::Wheeled => {
                let caption = title("trajectory over the map");
                if let Some(map) = robot_map(&run, &name, caption, &mut out.notes) {
                    out.files
                        .extend(write_figure(&map, out_dir, &stem("trajectory"))?);
                }
                if let Some(fig) = steering(&run, &name, &title, &mut out.notes) {
                    out.files
                        .extend(write_figure(&fig, out_dir, &stem("steering"))?);
                }
            }
            TraceKind::Quadrotor => {
                let road = run.model.as_ref().and_then(|m| m.road.as_ref());
                if road.is_none() {
                    out.notes
                        .push(format!("{name}: the road is not drawn (no scene)"));
                }
                let caption = title("ground track over the road");
                if let Some(track) = run.trace.xy(&name, "x_m", "y_m")
                    && let Some(map) = RoadMap::new(caption, track, road)
                {
                    out.files
                        .extend(write_figure(&map, out_dir, &stem("road"))?);
                }
                if let Some(fig) = cross_track(&run, &name, &title) {
                    out.files
                        .extend(write_figure(&fig, out_dir, &stem("cross_track"))?);
                }
            }
            TraceKind::Arm => {
                let fig = peg(&run, &name, title("peg-in-hole over time"));
                out.files.extend(write_figure(&fig, out_dir, &stem("peg"))?);
            }
        }
    }
    Ok(out)
}

fn robot_model<'a>(model: Option<&'a Model>, name: &str) -> Option<&'a RoverModel> {
    model?
        .robots
        .iter()
        .filter_map(|r| r.as_rover())
        .find(|r| r.name == name)
}

fn robot_map(
    run: &RunFolder,
    name: &str,
    caption: String,
    notes: &mut Vec<String>,
) -> Option<RobotMap> {
    let trajectory = run.trace.xy(name, "x_m", "y_m")?;
    let odometry = run
        .trace
        .xy(name, "odom_x_m", "odom_y_m")
        .unwrap_or_default();
    let robot = robot_model(run.model.as_ref(), name);
    let goal = robot.map(|r| Goal {
        centre_m: (r.goal_m[0], r.goal_m[1]),
        radius_m: r.goal_radius_m,
    });
    let plans: Vec<Vec<(f64, f64)>> = run
        .plans
        .get(name)
        .map(|p| {
            p.iter()
                .map(|v| v.iter().map(|q| (q[0], q[1])).collect())
                .collect()
        })
        .unwrap_or_default();
    let waypoints = match robot.map(|r| (&r.controller, r.start)) {
        Some((Controller::GoToGoal(g), start)) => std::iter::once((start.x, start.y))
            .chain(g.waypoints.iter().map(|w| (w[0], w[1])))
            .chain(std::iter::once((g.goal[0], g.goal[1])))
            .collect(),
        Some((Controller::Navigation(_), _)) if plans.is_empty() => {
            notes.push(format!(
                "{name}: global plans are not drawn: report.json and trace.csv do not hold them; \
                 `roboloop run --record` writes them to run.mcap, which `plot` reads"
            ));
            Vec::new()
        }
        _ => Vec::new(),
    };
    let footprints = run.model.as_ref().map(footprints).unwrap_or_default();
    RobotMap::new(
        caption, trajectory, odometry, footprints, goal, plans, waypoints,
    )
}

/// The headings of `name` where its controller sampled them (at its period, while it still
/// ran its task, before the run ended) and their changes: the series of the report's
/// `steering_angle_*`. With the controller's rate in Hz; `None` for the rate when it is
/// unknown (no scene) or the trace misses some samples, and every trace row is used.
pub fn steering_samples(run: &RunFolder, name: &str) -> Option<(Steering, Option<f64>)> {
    let yaw = run.trace.column(name, "yaw_rad")?;
    let t = &run.trace.t_secs;
    let sampled = run
        .model
        .as_ref()
        .zip(robot_model(run.model.as_ref(), name))
        .and_then(|(m, r)| {
            let mut end = run.report.steps;
            let report = run.report.robots.get(name);
            if let Some(t_goal) = report.and_then(|r| r.metrics.get("time_to_goal_secs")) {
                end = end.min((t_goal / m.dt_secs).round() as u64);
            }
            let rows = control_rows(t, m.dt_secs, r.control_period, m.trace_period, end)?;
            Some((rows, 1.0 / (r.control_period as f64 * m.dt_secs)))
        });
    let (rows, hz) = match sampled {
        Some((rows, hz)) => (rows, Some(hz)),
        None => ((0..t.len()).collect(), None),
    };
    let steering = Steering::of(rows.iter().map(|&i| (t[i], yaw[i])).collect());
    Some((steering, hz))
}

fn steering(
    run: &RunFolder,
    name: &str,
    title: &dyn Fn(&str) -> String,
    notes: &mut Vec<String>,
) -> Option<Panels> {
    let (steering, hz) = steering_samples(run, name)?;
    let rate = match hz {
        Some(hz) => format!("{hz:.0} Hz"),
        None => {
            notes.push(format!(
                "{name}: steering sampled at every trace row (the controller's rate is unknown \
                 or not a multiple of the trace's)"
            ));
            "the trace rate".into()
        }
    };
    // The heading unwrapped by its own changes, so a turn through +-pi reads as one line.
    let mut psi = steering.heading.first().map_or(0.0, |h| h.1);
    let unwrapped: Vec<(f64, f64)> = steering
        .heading
        .first()
        .copied()
        .into_iter()
        .chain(steering.change.iter().map(|&(t, d)| {
            psi += d;
            (t, psi)
        }))
        .collect();
    let caption = title(&format!(
        "steering-angle change at {rate}, max |Δψ| = {:.3} rad",
        steering.max_abs_change_rad()
    ));
    Some(Panels {
        caption,
        panels: vec![
            Panel {
                x_desc: "t (s)".into(),
                y_desc: "heading ψ (rad)".into(),
                series: vec![Series {
                    label: "ψ(k), ground truth, unwrapped".into(),
                    points: unwrapped,
                    color: REFERENCE,
                    markers: false,
                }],
                levels: Vec::new(),
            },
            Panel {
                x_desc: "t (s)".into(),
                y_desc: "Δψ(k) (rad)".into(),
                series: vec![Series {
                    label: "Δψ(k) = wrap(ψ(k) − ψ(k−1))".into(),
                    points: steering.change,
                    color: TRAJECTORY,
                    markers: true,
                }],
                levels: vec![
                    Level {
                        label: "±0.2 rad (binary-segnet paper)".into(),
                        values: vec![-0.2, 0.2],
                        color: SECONDARY,
                    },
                    Level {
                        label: "±0.05 rad (IRDC-Net paper)".into(),
                        values: vec![-0.05, 0.05],
                        color: PLANNED,
                    },
                ],
            },
        ],
    })
}

fn cross_track(run: &RunFolder, name: &str, title: &dyn Fn(&str) -> String) -> Option<Panels> {
    let road = run.model.as_ref()?.road.as_ref()?;
    let track = run.trace.xy(name, "x_m", "y_m")?;
    let along = run.trace.column(name, "along_road_m")?;
    let points: Vec<(f64, f64)> = track
        .iter()
        .zip(along)
        .map(|(&(x, y), &s)| {
            (
                s,
                road.centreline
                    .project(nalgebra::Vector2::new(x, y))
                    .lateral_m,
            )
        })
        .collect();
    let rms = run
        .report
        .robots
        .get(name)
        .and_then(|r| r.metrics.get("cross_track_rms_m"))
        .map_or_else(String::new, |v| format!(", RMS {v:.3} m while following"));
    Some(Panels {
        caption: title(&format!("distance from the centre line{rms}")),
        panels: vec![Panel {
            x_desc: "distance along the road (m)".into(),
            y_desc: "lateral offset, + left (m)".into(),
            series: vec![Series {
                label: "ground track − centre line".into(),
                points,
                color: TRAJECTORY,
                markers: false,
            }],
            levels: Vec::new(),
        }],
    })
}

fn peg(run: &RunFolder, name: &str, caption: String) -> Panels {
    let t = &run.trace.t_secs;
    let series = |column: &str, label: &str, color| Series {
        label: label.into(),
        points: run
            .trace
            .column(name, column)
            .map(|v| t.iter().copied().zip(v.iter().copied()).collect())
            .unwrap_or_default(),
        color,
        markers: false,
    };
    let panel = |y_desc: &str, s: Series| Panel {
        x_desc: "t (s)".into(),
        y_desc: y_desc.into(),
        series: vec![s],
        levels: Vec::new(),
    };
    Panels {
        caption,
        panels: vec![
            panel(
                "peg-tip height z (m)",
                series("tip_z_m", "peg tip, world z", REFERENCE),
            ),
            panel(
                "wrist force (N)",
                series("force_filtered_n", "filtered insertion force", TRAJECTORY),
            ),
            panel(
                "holes inserted",
                series("holes_inserted", "holes inserted so far", PLANNED),
            ),
        ],
    }
}
