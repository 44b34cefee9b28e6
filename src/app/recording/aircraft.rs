//! A multi-agent episode in a recording: every aircraft its own entity tree
//! (`map/aircraft/<k>` with its body, heading and separation ring, `map/paths/aircraft/<k>`,
//! `eval/aircraft/<k>/separation`) in its figure colour, from the episode's first step to its
//! last; an aircraft that leaves the airspace is cleared from the map (and its separation
//! line broken) at the step after its last.

use super::episodes::changed;
use super::*;
use crate::protocol::multi::Flights;

/// One aircraft's per-step columns over the recorded episodes; rows are the recording's
/// (`EpisodeColumns::time`), only where it flies.
#[derive(Debug, Default)]
pub(super) struct AircraftColumns {
    /// Rows at which it flies.
    pub(super) rows: Vec<usize>,
    pub(super) position: Vec<[f32; 3]>,
    pub(super) heading: Vec<[f32; 2]>,
    /// Its radius (its speed) where it changes.
    pub(super) radius: Vec<(usize, f32)>,
    /// Whether it is in conflict, where that changes.
    pub(super) conflict: Vec<(usize, bool)>,
    /// Its distance to its nearest hazard.
    pub(super) separation: Vec<(usize, f64)>,
    /// Rows at which it has just left the airspace (cleared there).
    pub(super) left: Vec<usize>,
}

/// Aircraft `k`'s colour (the figures').
pub(super) fn colour(k: usize) -> [u8; 4] {
    let [r, g, b] = crate::app::figures::multi::aircraft_rgb(k);
    [r, g, b, 255]
}

/// Aircraft `k`'s label: `aircraft <k>`, with its controller where it is not a learner.
pub(super) fn label(exp: &Experiment, k: usize) -> String {
    match exp
        .scenario
        .aircraft
        .get(k)
        .and_then(|a| a.control.baseline())
    {
        Some(name) => format!("aircraft {k} ({name})"),
        None => format!("aircraft {k}"),
    }
}

/// The series styles of a multi-agent evaluation: each aircraft's distance to its nearest
/// hazard in its colour.
pub(super) fn series_styles(exp: &Experiment) -> Vec<(String, String, [u8; 3])> {
    (0..exp.scenario.aircraft.len())
        .map(|k| {
            (
                format!("eval/aircraft/{k}/separation"),
                label(exp, k),
                crate::app::figures::multi::aircraft_rgb(k),
            )
        })
        .collect()
}

impl super::episodes::EpisodeColumns {
    /// The states of multi-agent episode `flights` as rows from `first_eval_step` on: every
    /// aircraft while it flies, every scripted intruder, each ring's state.
    pub(super) fn push_flights(
        &mut self,
        exp: &Experiment,
        episode: usize,
        flights: &Flights,
        first_eval_step: i64,
    ) {
        let sep = exp.scenario.safety.separation_m;
        let n_int = flights.intruders.len();
        if self.aircraft.len() < flights.aircraft.len() {
            self.aircraft
                .resize_with(flights.aircraft.len(), AircraftColumns::default);
        }
        for t in 0..flights.len() {
            let row = self.push_time(exp, episode, t, first_eval_step);
            if t == 0 {
                // (An intruder the spawn rule could not place this episode is absent.)
                self.intruders_of_episode(n_int, row);
            }
            for (k, f) in flights.aircraft.iter().enumerate() {
                let col = &mut self.aircraft[k];
                let Some(s) = f.states.get(t) else {
                    if t == f.states.len() {
                        col.left.push(row);
                    }
                    continue;
                };
                col.rows.push(row);
                col.position.push([s[0], s[1], 0.0]);
                col.heading.push([s[2].cos() * 120.0, s[2].sin() * 120.0]);
                changed(&mut col.radius, row, t, s[3].max(4.0));
                changed(&mut col.conflict, row, t, f.conflict[t]);
                if let Some(d) = f.separation.get(t).filter(|d| d.is_finite()) {
                    col.separation.push((row, *d as f64));
                }
            }
            for j in 0..n_int {
                let path = &flights.intruders[j];
                let q = path[t.min(path.len().saturating_sub(1))];
                self.intruder_at(j, row, q);
                if sep > 0.0 {
                    // Red while any aircraft still flying is inside the ring.
                    let inside = flights.aircraft.iter().any(|f| {
                        f.states.get(t).is_some_and(|s| {
                            (((q[0] - s[0]).powi(2) + (q[1] - s[1]).powi(2)).sqrt() as f64) < sep
                        })
                    });
                    changed(&mut self.zones[j], row, t, inside);
                }
            }
        }
    }
}

impl Recorder {
    /// What a multi-agent episode logs once: at its first step every aircraft's path, body
    /// (label, colour), heading and ring and the scripted intruders' paths and shapes; at its
    /// last the closest any aircraft came to a hazard.
    pub(super) fn log_flights_rows(
        &self,
        exp: &Experiment,
        episode: usize,
        flights: &Flights,
    ) -> Result<()> {
        let n = flights.len();
        if n == 0 {
            return Ok(());
        }
        let at = |t: usize| self.at(exp, episode, t);
        at(0);
        let sep = exp.scenario.safety.separation_m;
        for (k, f) in flights.aircraft.iter().enumerate() {
            let c = rgba(colour(k));
            let path: Vec<[f32; 2]> = f.states.iter().map(|s| [s[0], s[1]]).collect();
            self.check(
                self.rec.log(
                    format!("map/paths/aircraft/{k}"),
                    &LineStrips2D::new([path])
                        .with_colors([c])
                        .with_radii([ui(1.5)])
                        .with_draw_order(DRAW_EPISODE),
                ),
            )?;
            self.check(
                self.rec.log(
                    format!("map/aircraft/{k}/body"),
                    &Points2D::new([[0.0f32, 0.0]])
                        .with_colors([c])
                        .with_labels([label(exp, k)]),
                ),
            )?;
            self.check(self.rec.log(
                format!("map/aircraft/{k}/heading"),
                &Arrows2D::from_vectors([[0.0f32, 0.0]]).with_colors([c]),
            ))?;
            if sep > 0.0 {
                self.check(self.rec.log(
                    format!("map/aircraft/{k}/zone"),
                    &LineStrips2D::new([ring([0.0, 0.0], sep / 2.0)]).with_colors([c]),
                ))?;
            }
        }
        if !flights.intruders.is_empty() {
            self.check(
                self.rec.log(
                    "map/paths/intruders",
                    &LineStrips2D::new(flights.intruders.clone())
                        .with_colors([rgba(GREY)])
                        .with_radii([ui(0.75)])
                        .with_draw_order(DRAW_EPISODE - 1.0),
                ),
            )?;
        }
        for (j, spec) in exp.scenario.intruders.iter().enumerate() {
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
        at(n - 1);
        let closest = flights
            .aircraft
            .iter()
            .flat_map(|f| f.separation.iter().copied())
            .fold(f32::INFINITY, f32::min);
        if closest.is_finite() {
            self.check(
                self.rec
                    .log("eval/min_separation", &Scalars::single(closest as f64)),
            )?;
        }
        Ok(())
    }

    /// Sends every aircraft's columns (`send`: the entity, its rows, the columns of a range
    /// of them) and clears each aircraft at the step after it left.
    pub(super) fn send_aircraft_columns(
        &self,
        c: &super::episodes::EpisodeColumns,
        send: &super::episodes::Send<'_>,
    ) -> Result<()> {
        use super::episodes::{boxed, send_headings, send_translations};
        for (k, a) in c.aircraft.iter().enumerate() {
            let own = colour(k);
            send_translations(send, &format!("map/aircraft/{k}"), &a.rows, &a.position)?;
            send_headings(
                send,
                &format!("map/aircraft/{k}/heading"),
                &a.rows,
                &a.heading,
            )?;
            let rows: Vec<usize> = a.radius.iter().map(|&(row, _)| row).collect();
            send(&format!("map/aircraft/{k}/body"), &rows, &|r| {
                boxed(
                    Points2D::update_fields()
                        .with_radii(a.radius[r].iter().map(|&(_, v)| v))
                        .columns_of_unit_batches(),
                )
            })?;
            // Its ring red and wider while it is in conflict.
            let rows: Vec<usize> = a.conflict.iter().map(|&(row, _)| row).collect();
            send(&format!("map/aircraft/{k}/zone"), &rows, &|r| {
                boxed(
                    LineStrips2D::update_fields()
                        .with_colors(
                            a.conflict[r.clone()]
                                .iter()
                                .map(|&(_, red)| rgba(if red { RED } else { own })),
                        )
                        .with_radii(
                            a.conflict[r]
                                .iter()
                                .map(|&(_, red)| ui(if red { 2.0 } else { 0.75 })),
                        )
                        .columns_of_unit_batches(),
                )
            })?;
            let rows: Vec<usize> = a.separation.iter().map(|&(row, _)| row).collect();
            send(&format!("eval/aircraft/{k}/separation"), &rows, &|r| {
                boxed(
                    Scalars::update_fields()
                        .with_scalars(a.separation[r].iter().map(|&(_, v)| v))
                        .columns_of_unit_batches(),
                )
            })?;
            for &row in &a.left {
                self.at_row(c.time[row]);
                self.check(
                    self.rec
                        .log(format!("map/aircraft/{k}"), &rerun::Clear::recursive()),
                )?;
                // (A gap in its separation line, not a line to the next episode.)
                self.check(self.rec.log(
                    format!("eval/aircraft/{k}/separation"),
                    &rerun::Clear::flat(),
                ))?;
            }
        }
        Ok(())
    }
}
