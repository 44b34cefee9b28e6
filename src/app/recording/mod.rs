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
//! - a multi-agent scenario's episodes have no `map/ownship`: every aircraft `k` is its own
//!   tree in its figure colour — per step `map/aircraft/<k>` (translation),
//!   `map/aircraft/<k>/heading`, `map/aircraft/<k>/body` (radius = speed, label
//!   `aircraft <k>`), `map/aircraft/<k>/zone` (half the separation: two rings touching are
//!   at the standard; red while it is in conflict), `eval/aircraft/<k>/separation`; per
//!   episode `map/paths/aircraft/<k>`; cleared (`Clear`) at the step after it left;
//! - per training iteration: `train/<metric>` for every plotted column of
//!   `agents::log::CORE` and the algorithm's metrics (the metric's `plot` names its view and colour);
//!   per validation: `validation/<column>`, `test/success_rate`;
//! - static, after the final evaluation (visible on every timeline, so the first view shows
//!   the outcome): `map/test_paths/successes`, `map/test_paths/failures`, the per-episode
//!   minimum separation `min_separation/{above,below,axes}` (own y-up 2-D view), and the
//!   text `about` (how to replay one episode).

mod aircraft;
pub(crate) mod blueprint;
mod episodes;
mod layout;
pub mod live;
mod overview;
mod selection;
mod series;
mod world;

pub use selection::EpisodeSelection;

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
        let metrics: Vec<&'static Metric> =
            CORE.iter().chain((exp.kind().entry().metrics)()).collect();
        let training = with_training.then_some(metrics.as_slice());
        let multi = exp.scenario.is_multi();
        blueprint::send(
            &rec,
            APPLICATION,
            &layout::layout(training, multi),
            &opening,
        )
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
        if multi {
            let styles = aircraft::series_styles(exp);
            let styles: Vec<(&str, &str, [u8; 3])> = styles
                .iter()
                .map(|(e, n, c)| (e.as_str(), n.as_str(), *c))
                .collect();
            r.log_styles(&styles)?;
        }
        Ok(r)
    }

    fn check(&self, r: rerun::RecordingStreamResult<()>) -> Result<()> {
        r.map_err(|e| rr_err(&self.path, e))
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
        // A multi-agent protocol's episode is recorded once (its first agent's row carries
        // every aircraft's flight): the agents' rows share the episode's timeline.
        // (An episode is kept when any of its agents' rows is: a failure of any aircraft.)
        let kept: std::collections::BTreeSet<usize> = episodes
            .iter()
            .filter(|e| selected.keeps(e))
            .map(|e| e.metrics.index)
            .collect();
        let chosen: Vec<&Episode> = episodes
            .iter()
            .filter(|e| kept.contains(&e.metrics.index) && e.metrics.agent.is_none_or(|a| a == 0))
            .collect();
        let mut cols = episodes::EpisodeColumns::default();
        for ep in &chosen {
            match &ep.flights {
                // Every aircraft of a multi-agent episode, start to end.
                Some(f) => {
                    self.log_flights_rows(exp, ep.metrics.index, f)?;
                    cols.push_flights(exp, ep.metrics.index, f, self.eval_step);
                    self.eval_step += f.len() as i64;
                }
                None => {
                    self.log_episode_rows(exp, ep)?;
                    cols.push(exp, ep, self.eval_step);
                    self.eval_step += ep.trajectory.ownship.len() as i64;
                }
            }
        }
        self.send_episode_columns(&cols)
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
