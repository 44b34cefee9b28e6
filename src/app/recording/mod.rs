//! Rerun recordings (`.rrd`, rerun 0.36 SDK) with a blueprint: a 2-D map of the airspace and
//! time series of the training metrics and separations.
//!
//! Timelines: `step` (training, environment steps), and for evaluation `episode` (index),
//! `sim_time` (seconds within the episode) and `eval_step` (steps across all episodes, so one
//! can scrub through every test episode in order). Positions are metres, y up: the 2-D view
//! draws image-style (y down), so the `map` root carries a static y-mirror transform.
//!
//! Entity paths (all under `map/` are spatial):
//! - static: `map/bounds`, `map/obstacles/circles`, `map/obstacles/rectangles`,
//!   `map/obstacles/separation` (inflated rings), `map/goal/region`, `map/goal/point`;
//! - per evaluation step: `map/ownship` (translation), `map/ownship/body` (radius = speed,
//!   red in conflict), `map/ownship/heading`, `map/intruders/<j>` (translation),
//!   `eval/separation`;
//! - per episode (at its first step): `map/paths/ownship`, `map/paths/intruders`,
//!   `map/intruders/<j>/body` (radius = speed, label j), `map/intruders/<j>/zone` (the
//!   separation ring; turns red while the ownship is inside); at its last step:
//!   `eval/min_separation`, `eval/success`;
//! - per training iteration: `train/<metric>` for every plotted column of
//!   `agents::log::CORE` and the algorithm's metrics (the metric's `plot` names its view and colour);
//!   per validation: `validation/<column>`, `test/success_rate`;
//! - static, after the final evaluation (visible on every timeline, so the first view shows
//!   the outcome): `map/test_paths/successes`, `map/test_paths/failures`, the per-episode
//!   minimum separation `min_separation/{above,below,axes}` (own y-up 2-D view), and the
//!   text `about` (how to replay one episode).

pub(crate) mod blueprint;
pub(crate) mod compare;
pub mod live;

use std::path::{Path, PathBuf};

use rerun::external::re_sdk_types::blueprint::components::ContainerKind;
use rerun::{
    Arrows2D, Boxes2D, Color, LineStrips2D, Points2D, RecordingStream, RecordingStreamBuilder,
    Scalars, SeriesLines, Transform3D,
};

use crate::agents::log::{CORE, LogRow, Metric, Plot};
use crate::app::eval_log::EvalRow;
use crate::error::{Error, Result};
use crate::experiment::Experiment;
use crate::protocol::Episode;
use crate::sim::scenario::Obstacle;
use blueprint::{Node, Opening};

/// The rerun application id of every workbench recording.
const APPLICATION: &str = "uas_workbench";

const BLUE: [u8; 4] = [40, 90, 200, 255];
const OBSTACLE: [u8; 4] = [60, 110, 220, 150];
const RED: [u8; 4] = [220, 40, 40, 255];
const BLACK: [u8; 4] = [30, 30, 30, 255];
const GREEN: [u8; 4] = [30, 150, 60, 255];
const GREY: [u8; 4] = [130, 130, 130, 255];
/// Draw order (higher on top) of the overview of every test trajectory, and of the episode
/// being replayed, which must show above it.
const DRAW_OVERVIEW: f32 = 5.0;
const DRAW_EPISODE: f32 = 25.0;
/// The series of each validation point (`Recorder::log_eval_row`): entity, legend name,
/// colour; `test/success_rate` only with `--test-curve`.
const EVAL_SERIES: [(&str, &str, [u8; 3]); 5] = [
    (
        "validation/success_rate",
        "validation success",
        [255, 127, 14],
    ),
    (
        "validation/min_separation_p5_m",
        "validation min sep p5 (m)",
        [31, 119, 180],
    ),
    (
        "validation/path_ratio",
        "validation path ratio",
        [44, 160, 44],
    ),
    (
        "validation/mean_return",
        "validation mean return",
        [148, 103, 189],
    ),
    (
        "test/success_rate",
        "test success (measurement only)",
        [214, 39, 40],
    ),
];
/// Width of plotted lines (points): wide enough to read on a laptop screen.
const LINE_WIDTH: f32 = 2.0;

/// A line or point radius in the viewer's UI points (rerun: a negative radius), so that a
/// line stays visible at any zoom of a 4 km airspace.
fn ui(points: f32) -> rerun::components::Radius {
    rerun::components::Radius::new_ui_points(points)
}

fn rgba(c: [u8; 4]) -> Color {
    Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3])
}

fn rr_err(path: &Path, e: impl std::fmt::Display) -> Error {
    let e = e.to_string();
    // rerun's file sink reports a failed write as its thread stopping.
    let hint = if e.contains("prematurely") || e.contains("No space") {
        " (the recording could not be written: is the disk full, or its folder gone?)"
    } else {
        ""
    };
    Error::Runtime(format!("recording {}: {e}{hint}", path.display()))
}

fn ring(center: [f64; 2], radius: f64) -> Vec<[f32; 2]> {
    (0..=72)
        .map(|k| {
            let a = k as f64 / 72.0 * std::f64::consts::TAU;
            [
                (center[0] + radius * a.cos()) as f32,
                (center[1] + radius * a.sin()) as f32,
            ]
        })
        .collect()
}

/// The layout: the airspace over the minimum-separation figure and the how-to text (tabs),
/// beside the time series — training metrics and validation for `run.rrd`, the per-step
/// separation for `eval.rrd`.
fn layout(training: Option<&[&Metric]>) -> Node {
    let q = |s: &str| vec![s.to_string()];
    let mut series: Vec<Node> = Vec::new();
    if let Some(metrics) = training {
        // One view per `Plot::Series` view name, in the order the metrics first name it.
        let mut views: Vec<(&str, Vec<String>)> = Vec::new();
        for m in metrics {
            if let Plot::Series { view, .. } = m.plot {
                let entry = format!("+ /train/{}", m.name);
                match views.iter_mut().find(|(v, _)| *v == view) {
                    Some((_, e)) => e.push(entry),
                    None => views.push((view, vec![entry])),
                }
            }
        }
        for (view, entries) in views {
            series.push(Node::view("TimeSeries", view, &entries));
        }
        series.push(Node::view(
            "TimeSeries",
            "Validation success (during training)",
            &[
                "+ /validation/success_rate".into(),
                "+ /test/success_rate".into(),
            ],
        ));
    } else {
        // eval.rrd opens on `eval_step`, where the per-step separation lives.
        series.push(Node::view(
            "TimeSeries",
            "Separation (evaluation)",
            &["+ /eval/separation".into(), "+ /eval/min_separation".into()],
        ));
    }
    let left = Node::container(
        ContainerKind::Vertical,
        vec![
            Node::view("2D", "Airspace", &q("+ /map/**")),
            Node::container(
                ContainerKind::Tabs,
                vec![
                    Node::view(
                        "2D",
                        "Minimum separation per test episode",
                        &q("+ /min_separation/**"),
                    ),
                    Node::view("TextDocument", "About this recording", &q("+ /about")),
                ],
                None,
            ),
        ],
        Some(&[3.0, 2.0]),
    );
    Node::container(
        ContainerKind::Horizontal,
        vec![left, Node::container(ContainerKind::Vertical, series, None)],
        Some(&[3.0, 2.0]),
    )
}

/// Rows per chunk of the episodes' per-step columns: large enough that the row ids and
/// time columns stay a small part of the file, small enough for the viewer's store.
const CHUNK_ROWS: usize = 8192;

/// The three evaluation timelines of one recorded step.
#[derive(Debug, Clone, Copy)]
struct StepTime {
    episode: i64,
    sim_time_s: f64,
    eval_step: i64,
}

/// The per-step data of the recorded episodes, column by column; components that rarely
/// change hold `(row, value)` only where the value changes (and at each episode's start).
#[derive(Debug, Default)]
struct EpisodeColumns {
    time: Vec<StepTime>,
    ownship: Vec<[f32; 3]>,
    heading: Vec<[f32; 2]>,
    /// Per intruder, its position at every row.
    intruders: Vec<Vec<[f32; 3]>>,
    radius: Vec<(usize, f32)>,
    conflict: Vec<(usize, bool)>,
    /// Per intruder, whether the ownship is inside its separation ring.
    zones: Vec<Vec<(usize, bool)>>,
    separation: Vec<(usize, f64)>,
}

impl EpisodeColumns {
    fn push(&mut self, exp: &Experiment, ep: &Episode, first_eval_step: i64) {
        let tr = &ep.trajectory;
        let n_int = tr.intruder_count;
        let sep = exp.scenario.safety.separation_m;
        if self.intruders.len() < n_int {
            self.intruders.resize(n_int, Vec::new());
            self.zones.resize(n_int, Vec::new());
        }
        fn changed<T: PartialEq + Copy>(col: &mut Vec<(usize, T)>, row: usize, t: usize, v: T) {
            if t == 0 || col.last().is_none_or(|&(_, last)| last != v) {
                col.push((row, v));
            }
        }
        for (t, own) in tr.ownship.iter().enumerate() {
            let row = self.time.len();
            self.time.push(StepTime {
                episode: ep.metrics.index as i64,
                sim_time_s: t as f64 * exp.scenario.dynamics.dt_s,
                eval_step: first_eval_step + t as i64,
            });
            self.ownship.push([own[0], own[1], 0.0]);
            self.heading
                .push([own[2].cos() * 120.0, own[2].sin() * 120.0]);
            changed(&mut self.radius, row, t, own[3].max(4.0));
            changed(&mut self.conflict, row, t, tr.conflict[t]);
            for j in 0..n_int {
                let q = tr.intruders[t * n_int + j];
                self.intruders[j].push([q[0], q[1], 0.0]);
                if sep > 0.0 {
                    let d = ((q[0] - own[0]).powi(2) + (q[1] - own[1]).powi(2)).sqrt() as f64;
                    changed(&mut self.zones[j], row, t, d < sep);
                }
            }
            if let Some(s) = tr.separation.get(t).filter(|s| s.is_finite()) {
                self.separation.push((row, *s as f64));
            }
        }
    }
}

/// Which evaluation episodes a recording holds step by step (`workbench eval --record`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EpisodeSelection {
    /// Every episode (the default).
    All,
    /// The failed ones.
    Failures,
    /// These episode indices.
    Indices(std::collections::BTreeSet<usize>),
}

impl EpisodeSelection {
    /// Parses `failures`, `all` or a list such as `3,17,200-210` against a protocol of
    /// `episodes` episodes (indices from 0).
    pub fn parse(spec: &str, episodes: usize) -> std::result::Result<Self, String> {
        match spec.trim() {
            "all" => return Ok(EpisodeSelection::All),
            "failures" => return Ok(EpisodeSelection::Failures),
            _ => {}
        }
        let index = |t: &str| -> std::result::Result<u64, String> {
            let k: usize = t.trim().parse().map_err(|_| {
                format!("`{t}` is not an episode index (use e.g. 3,17,200-210 or failures)")
            })?;
            if k >= episodes {
                return Err(format!(
                    "episode {k} is beyond the protocol's {episodes} episodes (0–{})",
                    episodes.saturating_sub(1)
                ));
            }
            Ok(k as u64)
        };
        let set = crate::app::ranges::parse(spec, index, episodes as u64)?
            .into_iter()
            .map(|k| k as usize)
            .collect();
        Ok(EpisodeSelection::Indices(set))
    }

    /// Whether `e` is recorded step by step.
    pub fn keeps(&self, e: &Episode) -> bool {
        match self {
            EpisodeSelection::All => true,
            EpisodeSelection::Failures => !e.metrics.success,
            EpisodeSelection::Indices(set) => set.contains(&e.metrics.index),
        }
    }
}

/// An open recording.
pub struct Recorder {
    rec: RecordingStream,
    path: PathBuf,
    /// Where the stream is written until [`Recorder::finish`] renames it to `path`: a
    /// killed process leaves no truncated `.rrd` under the real name (the temp file is
    /// removed by the next process that locks the folder).
    partial: PathBuf,
    eval_step: i64,
    /// The live stream to a viewer, when one was asked for.
    live: Option<live::LiveSink>,
    /// The training log's columns: the core metrics, then the experiment's algorithm's.
    metrics: Vec<&'static Metric>,
}

impl Recorder {
    /// Creates `path` with the blueprint and the static airspace of `exp`; with `live`, the
    /// recording is also streamed to a viewer as it is written.
    pub fn create(
        path: &Path,
        exp: &Experiment,
        with_training: bool,
        live: &live::LiveView,
    ) -> Result<Self> {
        let partial = crate::app::output::temp_path(path);
        let builder = RecordingStreamBuilder::new(APPLICATION)
            .recording_name(format!("{} ({})", exp.scenario.name, exp.scenario.summary));
        let live = live.open();
        let rec = match &live {
            None => builder.save(&partial),
            Some(sink) => {
                let file = rerun::sink::FileSink::new(&partial).map_err(|e| rr_err(path, e))?;
                let sinks: Vec<Box<dyn rerun::sink::LogSink>> =
                    vec![Box::new(file), Box::new(sink.clone())];
                builder.set_sinks(sinks)
            }
        }
        .map_err(|e| rr_err(path, e))?;
        let opening = if with_training {
            Opening {
                timeline: "step",
                extent: Some([0, exp.run.total_timesteps as i64]),
            }
        } else {
            Opening {
                timeline: "eval_step",
                extent: None,
            }
        };
        let metrics: Vec<&'static Metric> = CORE.iter().chain(exp.kind().entry().metrics).collect();
        let training = with_training.then_some(metrics.as_slice());
        blueprint::send(&rec, APPLICATION, &layout(training), &opening)
            .map_err(|e| rr_err(path, e))?;
        let r = Recorder {
            rec,
            path: path.to_path_buf(),
            partial,
            eval_step: 0,
            live,
            metrics,
        };
        r.log_world(exp)?;
        if with_training {
            r.log_series_styles()?;
        } else {
            r.log_styles(&[
                (
                    "eval/separation",
                    "distance to the nearest hazard (m)",
                    [23, 190, 207],
                ),
                ("eval/min_separation", "episode minimum (m)", [214, 39, 40]),
            ])?;
        }
        Ok(r)
    }

    fn check(&self, r: rerun::RecordingStreamResult<()>) -> Result<()> {
        r.map_err(|e| rr_err(&self.path, e))
    }

    fn log_world(&self, exp: &Experiment) -> Result<()> {
        let rec = &self.rec;
        self.check(rec.log_static("map", &Transform3D::from_scale([1.0, -1.0, 1.0])))?;
        let [x0, x1] = exp.scenario.map.x_m.map(|v| v as f32);
        let [y0, y1] = exp.scenario.map.y_m.map(|v| v as f32);
        self.check(
            rec.log_static(
                "map/bounds",
                &LineStrips2D::new([[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]])
                    .with_colors([rgba(GREY)])
                    .with_radii([ui(1.0)]),
            ),
        )?;
        let circles: Vec<(&[f64; 2], f64)> = exp
            .scenario
            .obstacles
            .iter()
            .filter_map(|o| match o {
                Obstacle::Circle { center_m, radius_m } => Some((center_m, *radius_m)),
                _ => None,
            })
            .collect();
        if !circles.is_empty() {
            self.check(
                rec.log_static(
                    "map/obstacles/circles",
                    &Points2D::new(circles.iter().map(|(c, _)| [c[0] as f32, c[1] as f32]))
                        .with_radii(circles.iter().map(|(_, r)| *r as f32))
                        .with_colors([rgba(OBSTACLE)]),
                ),
            )?;
        }
        let rects: Vec<(&[f64; 2], &[f64; 2])> = exp
            .scenario
            .obstacles
            .iter()
            .filter_map(|o| match o {
                Obstacle::Rectangle { x_m, y_m } => Some((x_m, y_m)),
                _ => None,
            })
            .collect();
        if !rects.is_empty() {
            self.check(
                rec.log_static(
                    "map/obstacles/rectangles",
                    &Boxes2D::from_mins_and_sizes(
                        rects.iter().map(|(x, y)| [x[0] as f32, y[0] as f32]),
                        rects
                            .iter()
                            .map(|(x, y)| [(x[1] - x[0]) as f32, (y[1] - y[0]) as f32]),
                    )
                    .with_colors([rgba(OBSTACLE)])
                    .with_radii([ui(1.0)]),
                ),
            )?;
        }
        let sep = exp.scenario.safety.separation_m;
        if sep > 0.0 && !exp.scenario.obstacles.is_empty() {
            let rings: Vec<Vec<[f32; 2]>> = exp
                .scenario
                .obstacles
                .iter()
                .map(|o| match o {
                    Obstacle::Circle { center_m, radius_m } => ring(*center_m, radius_m + sep),
                    Obstacle::Rectangle { x_m, y_m } => {
                        let (a, b, c, d) = (x_m[0] - sep, x_m[1] + sep, y_m[0] - sep, y_m[1] + sep);
                        [[a, c], [b, c], [b, d], [a, d], [a, c]]
                            .map(|p| [p[0] as f32, p[1] as f32])
                            .to_vec()
                    }
                })
                .collect();
            self.check(
                rec.log_static(
                    "map/obstacles/separation",
                    &LineStrips2D::new(rings)
                        .with_colors([rgba(RED)])
                        .with_radii([ui(1.0)]),
                ),
            )?;
        }
        self.check(
            rec.log_static(
                "map/goal/region",
                &LineStrips2D::new([ring(
                    exp.scenario.goal.position_m,
                    exp.scenario.goal.radius_m,
                )])
                .with_colors([rgba(GREEN)])
                .with_radii([ui(1.0)]),
            ),
        )?;
        let g = exp.scenario.goal.position_m;
        self.check(
            rec.log_static(
                "map/goal/point",
                &Points2D::new([[g[0] as f32, g[1] as f32]])
                    .with_radii([15.0])
                    .with_colors([rgba(GREEN)])
                    .with_labels(["goal"]),
            ),
        )?;
        Ok(())
    }

    fn log_series_styles(&self) -> Result<()> {
        let train: Vec<(String, &str, [u8; 3])> = self
            .metrics
            .iter()
            .filter_map(|m| match m.plot {
                Plot::Series { color, .. } => Some((format!("train/{}", m.name), m.name, color)),
                _ => None,
            })
            .collect();
        self.log_styles(&train)?;
        self.log_styles(&EVAL_SERIES)
    }

    /// Names, colours and widths of plotted series, once (static).
    fn log_styles(&self, styles: &[(impl AsRef<str>, &str, [u8; 3])]) -> Result<()> {
        for (entity, name, [r, g, b]) in styles {
            self.check(
                self.rec.log_static(
                    entity.as_ref(),
                    &SeriesLines::new()
                        .with_names([*name])
                        .with_colors([Color::from_rgb(*r, *g, *b)])
                        .with_widths([LINE_WIDTH]),
                ),
            )?;
        }
        Ok(())
    }

    /// Logs one validation evaluation on the `step` timeline: `validation/<column>`, and
    /// `test/success_rate` when the row has the test protocol's count.
    pub fn log_eval_row(&self, row: &EvalRow) -> Result<()> {
        self.rec.reset_time();
        self.rec.set_time_sequence("step", row.step as i64);
        // In the order of `EVAL_SERIES`.
        let values = [
            Some(row.success_rate),
            row.min_separation_p5_m,
            row.path_ratio,
            Some(row.mean_return),
            row.test_successes
                .zip(row.test_episodes)
                .map(|(k, n)| k as f64 / n.max(1) as f64),
        ];
        for ((entity, _, _), v) in EVAL_SERIES.iter().zip(values) {
            if let Some(v) = v.filter(|v| v.is_finite()) {
                self.check(self.rec.log(*entity, &Scalars::single(v)))?;
            }
        }
        Ok(())
    }

    /// Logs one training-log row on the `step` timeline (the plotted metrics).
    pub fn log_training_row(&self, row: &LogRow) -> Result<()> {
        self.rec.reset_time();
        self.rec.set_time_sequence("step", row.step as i64);
        for m in self.metrics.iter().filter(|m| m.plot != Plot::None) {
            let v = row.get(m.name);
            if v.is_finite() {
                self.check(
                    self.rec
                        .log(format!("train/{}", m.name), &Scalars::single(v)),
                )?;
            }
        }
        Ok(())
    }

    /// Logs every evaluation episode, step by step. Aircraft are entities with a per-step
    /// translation (`map/ownship`, `map/intruders/<j>`) carrying their body (radius = speed)
    /// and, for intruders, the separation ring; colours change only when a conflict starts
    /// or ends, so a 500-episode evaluation stays a few MB.
    pub fn log_episodes(&mut self, exp: &Experiment, episodes: &[Episode]) -> Result<()> {
        self.log_selected_episodes(exp, episodes, &EpisodeSelection::All)
    }

    /// [`Recorder::log_episodes`] with only the `selected` episodes step by step; the
    /// static overview (all trajectories, minimum separations) still covers every one.
    pub fn log_selected_episodes(
        &mut self,
        exp: &Experiment,
        episodes: &[Episode],
        selected: &EpisodeSelection,
    ) -> Result<()> {
        self.log_overview(exp, episodes)?;
        let chosen: Vec<&Episode> = episodes.iter().filter(|e| selected.keeps(e)).collect();
        let mut cols = EpisodeColumns::default();
        for ep in &chosen {
            self.log_episode_rows(exp, ep)?;
            cols.push(exp, ep, self.eval_step);
            self.eval_step += ep.trajectory.ownship.len() as i64;
        }
        self.send_episode_columns(&cols)
    }

    /// What an episode logs once: at its first step its paths and the aircraft's shapes, at
    /// its last its outcome.
    fn log_episode_rows(&self, exp: &Experiment, ep: &Episode) -> Result<()> {
        let tr = &ep.trajectory;
        let n = tr.ownship.len();
        if n == 0 {
            return Ok(());
        }
        let n_int = tr.intruder_count;
        let at = |t: usize| {
            self.rec.reset_time();
            self.rec
                .set_time_sequence("episode", ep.metrics.index as i64);
            self.rec
                .set_duration_secs("sim_time", t as f64 * exp.scenario.dynamics.dt_s);
            self.rec
                .set_time_sequence("eval_step", self.eval_step + t as i64);
        };
        at(0);
        let path: Vec<[f32; 2]> = tr.ownship.iter().map(|o| [o[0], o[1]]).collect();
        self.check(
            self.rec.log(
                "map/paths/ownship",
                &LineStrips2D::new([path])
                    .with_colors([rgba(BLUE)])
                    .with_radii([ui(1.5)])
                    .with_draw_order(DRAW_EPISODE),
            ),
        )?;
        if n_int > 0 {
            let paths: Vec<Vec<[f32; 2]>> = (0..n_int)
                .map(|j| {
                    tr.intruders
                        .iter()
                        .skip(j)
                        .step_by(n_int)
                        .copied()
                        .collect()
                })
                .collect();
            self.check(
                self.rec.log(
                    "map/paths/intruders",
                    &LineStrips2D::new(paths)
                        .with_colors([rgba(GREY)])
                        .with_radii([ui(0.75)])
                        .with_draw_order(DRAW_EPISODE - 1.0),
                ),
            )?;
        }
        let sep = exp.scenario.safety.separation_m;
        for (j, spec) in exp.scenario.intruders.iter().enumerate().take(n_int) {
            self.check(
                self.rec.log(
                    format!("map/intruders/{}/body", j + 1),
                    &Points2D::new([[0.0f32, 0.0]])
                        .with_radii([(spec.speed_mps as f32).max(4.0)])
                        .with_colors([rgba(BLACK)])
                        .with_labels([format!("{}", j + 1)]),
                ),
            )?;
            if sep > 0.0 {
                self.check(self.rec.log(
                    format!("map/intruders/{}/zone", j + 1),
                    &LineStrips2D::new([ring([0.0, 0.0], sep)]),
                ))?;
            }
        }
        self.check(
            self.rec
                .log("map/ownship/body", &Points2D::new([[0.0f32, 0.0]])),
        )?;
        at(n - 1);
        self.check(self.rec.log(
            "eval/min_separation",
            &Scalars::single(ep.metrics.min_separation_m as f64),
        ))?;
        self.check(self.rec.log(
            "eval/success",
            &Scalars::single(ep.metrics.success as u8 as f64),
        ))
    }

    /// Sends the per-step data of every recorded episode column-wise (`send_columns`), in
    /// chunks of at most [`CHUNK_ROWS`] rows per entity.
    fn send_episode_columns(&self, c: &EpisodeColumns) -> Result<()> {
        type Cols = Box<dyn Iterator<Item = rerun::SerializedComponentColumn>>;
        let send = |entity: &str,
                    rows: &[usize],
                    make: &dyn Fn(std::ops::Range<usize>) -> rerun::SerializationResult<Cols>|
         -> Result<()> {
            for start in (0..rows.len()).step_by(CHUNK_ROWS) {
                let range = start..(start + CHUNK_ROWS).min(rows.len());
                let part = &rows[range.clone()];
                let times = [
                    rerun::TimeColumn::new_sequence(
                        "episode",
                        part.iter().map(|&r| c.time[r].episode),
                    ),
                    rerun::TimeColumn::new_duration_secs(
                        "sim_time",
                        part.iter().map(|&r| c.time[r].sim_time_s),
                    ),
                    rerun::TimeColumn::new_sequence(
                        "eval_step",
                        part.iter().map(|&r| c.time[r].eval_step),
                    ),
                ];
                let cols = make(range).map_err(|e| rr_err(&self.path, e))?;
                self.check(self.rec.send_columns(entity, times, cols))?;
            }
            Ok(())
        };
        fn boxed<I: Iterator<Item = rerun::SerializedComponentColumn> + 'static>(
            r: rerun::SerializationResult<I>,
        ) -> rerun::SerializationResult<Box<dyn Iterator<Item = rerun::SerializedComponentColumn>>>
        {
            r.map(|i| Box::new(i) as Box<dyn Iterator<Item = _>>)
        }
        let every: Vec<usize> = (0..c.time.len()).collect();
        let color = |red: bool| rgba(if red { RED } else { BLUE });

        // Every step: where the aircraft are and where the ownship heads.
        send("map/ownship", &every, &|r| {
            boxed(
                Transform3D::update_fields()
                    .with_many_translation(c.ownship[r].iter().copied())
                    .columns_of_unit_batches(),
            )
        })?;
        send("map/ownship/heading", &every, &|r| {
            boxed(
                Arrows2D::update_fields()
                    .with_vectors(c.heading[r].iter().copied())
                    .columns_of_unit_batches(),
            )
        })?;
        for (j, positions) in c.intruders.iter().enumerate() {
            send(&format!("map/intruders/{}", j + 1), &every, &|r| {
                boxed(
                    Transform3D::update_fields()
                        .with_many_translation(positions[r].iter().copied())
                        .columns_of_unit_batches(),
                )
            })?;
        }
        // Where they change: the ownship's radius (its speed), its colour (red in conflict),
        // each intruder ring's colour and width (red, wider, while the ownship is inside).
        let rows: Vec<usize> = c.radius.iter().map(|&(row, _)| row).collect();
        send("map/ownship/body", &rows, &|r| {
            boxed(
                Points2D::update_fields()
                    .with_radii(c.radius[r].iter().map(|&(_, v)| v))
                    .columns_of_unit_batches(),
            )
        })?;
        let rows: Vec<usize> = c.conflict.iter().map(|&(row, _)| row).collect();
        send("map/ownship/body", &rows, &|r| {
            boxed(
                Points2D::update_fields()
                    .with_colors(c.conflict[r].iter().map(|&(_, red)| color(red)))
                    .columns_of_unit_batches(),
            )
        })?;
        send("map/ownship/heading", &rows, &|r| {
            boxed(
                Arrows2D::update_fields()
                    .with_colors(c.conflict[r].iter().map(|&(_, red)| color(red)))
                    .columns_of_unit_batches(),
            )
        })?;
        for (j, zone) in c.zones.iter().enumerate() {
            let rows: Vec<usize> = zone.iter().map(|&(row, _)| row).collect();
            send(&format!("map/intruders/{}/zone", j + 1), &rows, &|r| {
                boxed(
                    LineStrips2D::update_fields()
                        .with_colors(
                            zone[r.clone()]
                                .iter()
                                .map(|&(_, inside)| rgba(if inside { RED } else { BLACK })),
                        )
                        .with_radii(
                            zone[r]
                                .iter()
                                .map(|&(_, inside)| ui(if inside { 2.0 } else { 0.75 })),
                        )
                        .columns_of_unit_batches(),
                )
            })?;
        }
        // The distance to the nearest hazard, where there is one.
        let rows: Vec<usize> = c.separation.iter().map(|&(row, _)| row).collect();
        send("eval/separation", &rows, &|r| {
            boxed(
                Scalars::update_fields()
                    .with_scalars(c.separation[r].iter().map(|&(_, v)| v))
                    .columns_of_unit_batches(),
            )
        })
    }

    /// What the evaluation shows at first open, whatever the timeline (static data): every
    /// test trajectory on the map (successes blue, failures red), the paper's Fig. 9 / 11 /
    /// 12 — each episode's minimum separation against the experiment's yardstick — and a
    /// text saying how to replay one episode.
    fn log_overview(&self, exp: &Experiment, episodes: &[Episode]) -> Result<()> {
        let path = |e: &Episode| -> Vec<[f32; 2]> {
            e.trajectory.ownship.iter().map(|o| [o[0], o[1]]).collect()
        };
        let (ok, failed): (Vec<&Episode>, Vec<&Episode>) =
            episodes.iter().partition(|e| e.metrics.success);
        for (entity, set, color, radius, order) in [
            (
                "map/test_paths/successes",
                &ok,
                [40, 90, 200, 90],
                0.5,
                DRAW_OVERVIEW,
            ),
            (
                "map/test_paths/failures",
                &failed,
                RED,
                1.0,
                DRAW_OVERVIEW + 1.0,
            ),
        ] {
            self.check(
                self.rec.log_static(
                    entity,
                    &LineStrips2D::new(set.iter().map(|e| path(e)))
                        .with_colors([rgba(color)])
                        .with_radii([ui(radius)])
                        .with_draw_order(order),
                ),
            )?;
        }

        // Minimum separation per episode: x = episode index, y = metres, y up; x scaled so
        // the plot is twice as wide as tall.
        let yard = crate::app::figures::registry::yardstick_m(exp) as f32;
        let mins: Vec<f32> = episodes
            .iter()
            .map(|e| e.metrics.min_separation_m.min(1e6))
            .collect();
        let top = mins
            .iter()
            .copied()
            .filter(|m| m.is_finite())
            .fold(yard.max(1.0), f32::max)
            * 1.1;
        let n = episodes.len().max(1) as f32;
        let sx = 2.0 * top / n;
        self.check(
            self.rec
                .log_static("min_separation", &Transform3D::from_scale([1.0, -1.0, 1.0])),
        )?;
        let dot = |i: usize, m: f32| [i as f32 * sx, m];
        let r = (top / 150.0).max(0.5);
        for (entity, keep, color) in [
            ("min_separation/above", true, BLUE),
            ("min_separation/below", false, RED),
        ] {
            self.check(
                self.rec.log_static(
                    entity,
                    &Points2D::new(
                        mins.iter()
                            .enumerate()
                            .filter(|(_, m)| (**m >= yard) == keep)
                            .map(|(i, m)| dot(i, *m)),
                    )
                    .with_radii([r])
                    .with_colors([rgba(color)]),
                ),
            )?;
        }
        let w = n * sx;
        self.check(
            self.rec.log_static(
                "min_separation/axes",
                &LineStrips2D::new([
                    vec![[0.0, top], [0.0, 0.0], [w, 0.0]],
                    vec![[0.0, yard], [w, yard]],
                ])
                .with_colors([rgba(GREY), [255, 140, 0, 255].into()])
                .with_radii([r * 0.4, r * 0.6])
                .with_labels([
                    format!("0 … {:.0} m, episodes 0 … {}", top, episodes.len()),
                    format!("{yard:.0} m"),
                ]),
            ),
        )?;

        let failures: Vec<String> = failed
            .iter()
            .take(20)
            .map(|e| e.metrics.index.to_string())
            .collect();
        let text = format!(
            "# {name}: {k} / {total} test episodes succeeded\n\n\
             The map shows every test trajectory of the final evaluation: successes in \
             blue, failures in red{fail_list}. The other tab plots each episode's minimum \
             separation against {yard:.0} m (the paper's minimum-distance figure).\n\n\
             **Replay one episode step by step:** in the time panel at the bottom, switch the \
             timeline from `step` to `eval_step` (all episodes in order) or to `episode` (pick \
             the episode number, then scrub `sim_time`). The ownship is the blue disc (radius = \
             speed, red while in conflict), intruders are black with their separation rings.\n\n\
             The training curves live on the `step` timeline.",
            name = exp.scenario.name,
            k = ok.len(),
            total = episodes.len(),
            fail_list = if failures.is_empty() {
                String::new()
            } else {
                format!(" (episodes {})", failures.join(", "))
            },
        );
        self.check(self.rec.log_static(
            "about",
            &rerun::TextDocument::new(text).with_media_type(rerun::MediaType::markdown()),
        ))
    }

    /// Flushes and closes the file (writes the footer).
    pub fn finish(self) -> Result<()> {
        self.rec
            .flush_blocking()
            .map_err(|e| rr_err(&self.path, e))?;
        // Dropping the file sink writes the footer and closes the file.
        self.rec.disconnect();
        std::fs::rename(&self.partial, &self.path).map_err(|e| Error::io(&self.path, e))?;
        if let Some(live) = &self.live {
            use live::Closed;
            let dropped = live.dropped();
            let what = match live.close() {
                Closed::Delivered if dropped == 0 => None,
                Closed::Delivered => Some(format!("skipped {dropped} batches it could not take")),
                Closed::TimedOut => Some("did not take the end of the stream in time".into()),
                Closed::NoViewer => Some("was not connected at the end (absent or gone)".into()),
            };
            if let Some(what) = what {
                eprintln!(
                    "note: the live viewer at {} {what}; {} has everything",
                    live.url(),
                    self.path.display()
                );
            }
        }
        Ok(())
    }
}
