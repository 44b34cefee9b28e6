//! `workbench figures`: every figure of the paper (list in `../shared/notes/paper-facts.md`)
//! as a PNG, plus one animated GIF of a test episode per case, from real data: the training
//! logs of run directories and evaluations of their trained policies with the experiments'
//! protocols.

pub mod canvas;
pub mod curves;
pub mod map;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::evaluation::{self, Episode, EpisodeSpec, Summary};
use crate::experiment::{self, ActionMode, Experiment};
use crate::output::{atomic_write, prepare_dir};
use crate::ppo::PpoPolicy;
use crate::ppo::log::{LogRow, from_csv};
use crate::ppo::policy::CHECKPOINT_FILE;
use crate::run::{CONFIG_FILE, LOG_FILE};
use crate::time_limit::TimeLimit;
use canvas::{FONT, draw_err, save_png};

/// Training logs and (optionally) a trained policy of one experiment.
pub struct Case {
    pub exp: Arc<Experiment>,
    /// One log per seed run.
    pub logs: Vec<(PathBuf, Vec<LogRow>)>,
    /// Checkpoint of the policy used for evaluation figures.
    pub policy: Option<PathBuf>,
}

fn is_run_dir(d: &Path) -> bool {
    d.join(CONFIG_FILE).is_file() && d.join(LOG_FILE).is_file()
}

/// Collects run directories under `roots` (a root may itself be a run directory, or hold
/// them up to two levels down) and groups them by experiment.
pub fn discover(roots: &[PathBuf]) -> Result<BTreeMap<String, Case>> {
    let mut dirs = Vec::new();
    for root in roots {
        if !root.is_dir() {
            return Err(Error::Usage(format!("{} is not a folder", root.display())));
        }
        if is_run_dir(root) {
            dirs.push(root.clone());
            continue;
        }
        let mut level = vec![root.clone()];
        for _ in 0..2 {
            let mut next = Vec::new();
            for d in &level {
                let mut entries: Vec<PathBuf> = std::fs::read_dir(d)
                    .map_err(|e| Error::io(d, e))?
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.is_dir())
                    .collect();
                entries.sort();
                for p in entries {
                    if is_run_dir(&p) {
                        dirs.push(p);
                    } else {
                        next.push(p);
                    }
                }
            }
            level = next;
        }
    }
    let mut cases: BTreeMap<String, Case> = BTreeMap::new();
    for d in dirs {
        let exp = crate::run::stored_experiment(&d)?;
        let log_path = d.join(LOG_FILE);
        let text = std::fs::read_to_string(&log_path).map_err(|e| Error::io(&log_path, e))?;
        let log = from_csv(&text).map_err(|m| Error::Parse {
            origin: log_path.display().to_string(),
            message: m,
        })?;
        let ckpt = d.join(CHECKPOINT_FILE);
        let case = cases.entry(exp.name.clone()).or_insert_with(|| Case {
            exp: Arc::new(exp),
            logs: Vec::new(),
            policy: None,
        });
        case.logs.push((d.clone(), log));
        if case.policy.is_none() && ckpt.is_file() {
            case.policy = Some(ckpt);
        }
    }
    Ok(cases)
}

/// What `generate` produced.
#[derive(Debug, Default)]
pub struct Report {
    pub written: Vec<PathBuf>,
    /// (figure, reason) for figures that need data that was not given.
    pub skipped: Vec<(String, String)>,
}

/// The figures of each experiment: (file stem, what it shows).
pub const FIGURES: &[(&str, &[&str])] = &[
    (
        "static_circle",
        &[
            "fig01a_env_circle",
            "fig02a_reward_circle",
            "fig03_heading_circle",
            "anim_static_circle",
        ],
    ),
    (
        "static_rect",
        &[
            "fig01b_env_rect",
            "fig02b_reward_rect",
            "fig04_heading_rect",
            "anim_static_rect",
        ],
    ),
    (
        "static_circle_noisy_position",
        &[
            "fig02c_reward_noisy",
            "fig05a_heading_noisy",
            "fig12a_min_distance_noisy",
            "anim_static_circle_noisy_position",
        ],
    ),
    (
        "static_circle_inflated",
        &[
            "fig02d_reward_inflated",
            "fig05b_heading_inflated",
            "fig12b_min_distance_inflated",
            "anim_static_circle_inflated",
        ],
    ),
    (
        "moving_stochastic",
        &[
            "fig06_reward_term",
            "fig07a_reward_stochastic",
            "fig08_demo_stochastic",
            "fig09_min_distance_stochastic",
            "anim_moving_stochastic",
        ],
    ),
    (
        "moving_deterministic",
        &[
            "fig07b_reward_deterministic",
            "fig10_demo_deterministic",
            "fig11_min_distance_deterministic",
            "anim_moving_deterministic",
        ],
    ),
];

struct Evaluated {
    summary: Summary,
    episodes: Vec<Episode>,
    /// The protocol's first scenario flown with the mean action (demo and animation).
    demo: Episode,
}

fn evaluate_policy(exp: &Arc<Experiment>, ckpt: &Path) -> Result<Evaluated> {
    let mut policy = PpoPolicy::load(ckpt, exp)?;
    let (summary, episodes) = evaluation::evaluate(exp, &mut policy);
    let spec: EpisodeSpec = evaluation::episodes(exp)[0];
    let mut env = TimeLimit::new(
        crate::env::UasEnv::new(exp.clone(), 0),
        exp.episode.max_steps,
    );
    let demo = evaluation::run_episode(&mut env, &mut policy, &spec, ActionMode::Mean);
    Ok(Evaluated {
        summary,
        episodes,
        demo,
    })
}

fn builtin(name: &str) -> Result<Arc<Experiment>> {
    experiment::load(name, Path::new("/nonexistent"), &[]).map(Arc::new)
}

/// Generates the figures of `only` (or of every experiment) into `out`.
pub fn generate(cases: &BTreeMap<String, Case>, only: Option<&str>, out: &Path) -> Result<Report> {
    if let Some(name) = only
        && !FIGURES.iter().any(|(n, _)| *n == name)
    {
        return Err(Error::UnknownExperiment {
            name: name.to_string(),
            valid: FIGURES
                .iter()
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    prepare_dir(out)?;
    let mut report = Report::default();
    for (name, figures) in FIGURES {
        if only.is_some_and(|o| o != *name) {
            continue;
        }
        let case = cases.get(*name);
        let exp = match case {
            Some(c) => c.exp.clone(),
            None => builtin(name)?,
        };
        let evaluated = match case.and_then(|c| c.policy.as_ref()) {
            Some(ckpt) => Some(evaluate_policy(&exp, ckpt)?),
            None => None,
        };
        for fig in figures.iter() {
            let path = out.join(if fig.starts_with("anim_") {
                format!("{fig}.gif")
            } else {
                format!("{fig}.png")
            });
            let done = draw_figure(fig, &exp, case, evaluated.as_ref(), &path)?;
            match done {
                Ok(()) => report.written.push(path),
                Err(why) => report.skipped.push((fig.to_string(), why)),
            }
        }
    }
    Ok(report)
}

/// Draws one figure; `Ok(Err(reason))` when its data is missing.
fn draw_figure(
    fig: &str,
    exp: &Arc<Experiment>,
    case: Option<&Case>,
    ev: Option<&Evaluated>,
    path: &Path,
) -> Result<std::result::Result<(), String>> {
    let kind = fig.split('_').nth(1).unwrap_or("");
    let no_policy = || format!("no trained policy of `{}` given", exp.name);
    match kind {
        "env" => {
            let b = map::view_bounds(exp, &[]);
            let (w, h) = map::map_size(b, 800);
            let caption = format!("{} — obstacles (blue), goal (+)", exp.name);
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                map::draw_world(&mut chart, exp, false)?;
                legend(&mut chart)
            })?;
        }
        "reward" if fig.starts_with("fig06") => {
            let det = builtin("moving_deterministic")?;
            let curves = vec![
                (
                    format!(
                        "stochastic: c1 = {}, c2 = {}, c3 = {} px",
                        exp.reward.c_1, exp.reward.c_2, exp.reward.c_3
                    ),
                    exp.reward.clone(),
                ),
                (
                    format!(
                        "deterministic: c1 = {}, c2 = {}, c3 = {} px",
                        det.reward.c_1, det.reward.c_2, det.reward.c_3
                    ),
                    det.reward.clone(),
                ),
            ];
            save_png(path, 1000, 620, |root| curves::reward_term(root, &curves))?;
        }
        "reward" => {
            let Some(case) = case else {
                return Ok(Err(format!("no training logs of `{}` given", exp.name)));
            };
            let logs: Vec<Vec<LogRow>> = case.logs.iter().map(|(_, l)| l.clone()).collect();
            let Some(b) = curves::band(&logs) else {
                return Ok(Err("training logs have no finished episode".into()));
            };
            let caption = format!("Episode reward mean — {}", exp.name);
            let bands = [(exp.name.clone(), b)];
            save_png(path, 1000, 620, |root| {
                curves::reward_curves(root, &caption, &bands)
            })?;
        }
        "heading" => {
            let Some(ev) = ev else {
                return Ok(Err(no_policy()));
            };
            let b = map::view_bounds(exp, &[]);
            let (w, h) = map::map_size(b, 900);
            let caption = format!(
                "{} — {} / {} successful, heading every 15 steps",
                exp.name, ev.summary.successes, ev.summary.episodes
            );
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                map::draw_world(&mut chart, exp, true)?;
                map::heading_field(&mut chart, root, &ev.episodes, 15)?;
                legend(&mut chart)
            })?;
        }
        "demo" => {
            let Some(ev) = ev else {
                return Ok(Err(no_policy()));
            };
            let (every, label_every) = if exp.dynamics.speed_control {
                (3, 6)
            } else {
                (5, 10)
            };
            let b = map::view_bounds(exp, &[&ev.demo]);
            let (w, h) = map::map_size(b, 900);
            let caption = format!(
                "{} — test scenario 0, min distance {:.0} m",
                exp.name, ev.demo.metrics.min_separation_m
            );
            save_png(path, w, h, |root| {
                let mut chart = map::map_chart(root, &caption, b)?;
                map::demo(&mut chart, exp, &ev.demo, every, label_every)?;
                legend(&mut chart)
            })?;
        }
        "min" => {
            let Some(ev) = ev else {
                return Ok(Err(no_policy()));
            };
            let d: Vec<f32> = ev
                .summary
                .per_episode
                .iter()
                .map(|m| m.min_separation_m)
                .collect();
            let (sep, hazard) = if exp.intruders.is_empty() {
                // The static uncertainty cases are judged against the 75 m bound.
                (75.0, "obstacles")
            } else {
                (exp.safety.separation_m, "intruders")
            };
            let caption = format!("Minimum distance per test episode — {}", exp.name);
            save_png(path, 1000, 620, |root| {
                curves::min_distance_scatter(root, &caption, &d, sep, hazard)
            })?;
        }
        "static" | "moving" => {
            let Some(ev) = ev else {
                return Ok(Err(no_policy()));
            };
            animate(path, exp, &ev.demo)?;
        }
        other => {
            return Err(Error::Runtime(format!(
                "figure `{fig}`: unknown kind `{other}`"
            )));
        }
    }
    Ok(Ok(()))
}

fn legend<'a, 'b: 'a>(chart: &mut map::MapChart<'a, 'b>) -> std::result::Result<(), String> {
    curves::legend(chart, SeriesLabelPosition::UpperLeft)
}

/// An animated GIF of one episode: at most ~80 frames (one every 3 steps or more), 80 ms
/// per frame, the last held 1.5 s.
pub fn animate(path: &Path, exp: &Experiment, ep: &Episode) -> Result<()> {
    let fail = |m: String| Error::Runtime(format!("animation {}: {m}", path.display()));
    let b = map::view_bounds(exp, &[ep]);
    let (w, h) = map::map_size(b, 380);
    let tr = &ep.trajectory;
    let n = tr.intruder_count;
    let span = (b.0.1 - b.0.0).max(b.1.1 - b.1.0);
    // Aircraft drawn at least 1 % of the view wide so they stay visible in a small GIF.
    let body = |speed: f64| speed.max(0.01 * span);
    let mut frames = Vec::new();
    let steps = tr.ownship.len();
    let stride = (steps / 80).max(3);
    for t in (0..steps).step_by(stride).chain(std::iter::once(steps - 1)) {
        let rgb = canvas::render_rgb(w, h, |root| {
            let caption = format!("{}  t = {} s", exp.name, t as f64 * exp.dynamics.dt_s);
            let mut chart = map::map_chart(root, &caption, b)?;
            map::draw_world(&mut chart, exp, true)?;
            let own: Vec<(f64, f64)> = tr.ownship[..=t]
                .iter()
                .map(|o| (o[0] as f64, o[1] as f64))
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    own,
                    map::OWN_BLUE.stroke_width(2),
                )))
                .map_err(draw_err)?;
            let o = tr.ownship[t];
            let color = if tr.conflict[t] {
                map::SEP_RED
            } else {
                map::OWN_BLUE
            };
            chart
                .draw_series(std::iter::once(Polygon::new(
                    canvas::circle_points((o[0] as f64, o[1] as f64), body(o[3] as f64), 24),
                    color.filled(),
                )))
                .map_err(draw_err)?;
            for (j, spec) in exp.intruders.iter().enumerate() {
                let trail: Vec<(f64, f64)> = (0..=t)
                    .map(|k| tr.intruders[k * n + j])
                    .map(|p| (p[0] as f64, p[1] as f64))
                    .collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        trail,
                        BLACK.mix(0.4).stroke_width(1),
                    )))
                    .map_err(draw_err)?;
                let p = tr.intruders[t * n + j];
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        canvas::circle_points((p[0] as f64, p[1] as f64), body(spec.speed_mps), 24),
                        BLACK.filled(),
                    )))
                    .map_err(draw_err)?;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        canvas::circle_points(
                            (p[0] as f64, p[1] as f64),
                            exp.safety.separation_m,
                            48,
                        ),
                        BLACK.mix(0.5).stroke_width(1),
                    )))
                    .map_err(draw_err)?;
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("separation {:.0} m", tr.separation[t].min(99_999.0)),
                    (b.0.0 + 0.03 * span, b.1.0 + 0.03 * span),
                    (FONT, 14).into_font(),
                )))
                .map_err(draw_err)?;
            Ok(())
        })
        .map_err(fail)?;
        let mut rgba = RgbaImage::new(w, h);
        for (px, c) in rgba.pixels_mut().zip(rgb.chunks_exact(3)) {
            *px = image::Rgba([c[0], c[1], c[2], 255]);
        }
        let delay = if t + 1 == steps { 1500 } else { 80 };
        frames.push(Frame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(delay, 1),
        ));
    }
    let mut gif = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut gif, 20);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| fail(e.to_string()))?;
        enc.encode_frames(frames).map_err(|e| fail(e.to_string()))?;
    }
    atomic_write(path, &gif)
}
