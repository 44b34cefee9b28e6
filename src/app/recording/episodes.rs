//! Evaluation episodes step by step: per-step columns sent in chunks, per-episode paths
//! and rings.

use super::*;

/// Rows per chunk of the episodes' per-step columns: large enough that the row ids and
/// time columns stay a small part of the file, small enough for the viewer's store.
const CHUNK_ROWS: usize = 8192;

/// The three evaluation timelines of one recorded step.
#[derive(Debug, Clone, Copy)]
pub(super) struct StepTime {
    pub(super) episode: i64,
    pub(super) sim_time_s: f64,
    pub(super) eval_step: i64,
}

/// The per-step data of the recorded episodes, column by column; components that rarely
/// change hold `(row, value)` only where the value changes (and at each episode's start).
#[derive(Debug, Default)]
pub(super) struct EpisodeColumns {
    pub(super) time: Vec<StepTime>,
    /// The single ownship at every row (empty for multi-agent episodes).
    ownship: Vec<[f32; 3]>,
    heading: Vec<[f32; 2]>,
    /// Per intruder, its positions.
    pub(super) intruders: Vec<IntruderColumns>,
    radius: Vec<(usize, f32)>,
    conflict: Vec<(usize, bool)>,
    /// Per intruder, whether the ownship (any aircraft, multi-agent) is inside its
    /// separation ring.
    pub(super) zones: Vec<Vec<(usize, bool)>>,
    separation: Vec<(usize, f64)>,
    /// A multi-agent scenario's aircraft, each its own entity tree.
    pub(super) aircraft: Vec<super::aircraft::AircraftColumns>,
}

/// One intruder's positions at the rows of the episodes it flies in, and the first rows of
/// the episodes it does not (a randomised count): it is cleared there.
#[derive(Debug, Clone, Default)]
pub(super) struct IntruderColumns {
    pub(super) rows: Vec<usize>,
    pub(super) position: Vec<[f32; 3]>,
    pub(super) absent: Vec<usize>,
}

impl EpisodeColumns {
    /// Room for `n` intruders; the ones beyond `n` of an episode starting at `row` are
    /// marked absent there.
    pub(super) fn intruders_of_episode(&mut self, n: usize, row: usize) {
        if self.intruders.len() < n {
            self.intruders.resize(n, IntruderColumns::default());
            self.zones.resize(n, Vec::new());
        }
        for col in &mut self.intruders[n..] {
            col.absent.push(row);
        }
    }

    /// Intruder `j`'s position at `row`.
    pub(super) fn intruder_at(&mut self, j: usize, row: usize, q: [f32; 2]) {
        let col = &mut self.intruders[j];
        col.rows.push(row);
        col.position.push([q[0], q[1], 0.0]);
    }
}

/// Pushes `(row, v)` onto a column of changes at state `t` of an episode: at its first state,
/// and where the value changes.
pub(super) fn changed<T: PartialEq + Copy>(col: &mut Vec<(usize, T)>, row: usize, t: usize, v: T) {
    if t == 0 || col.last().is_none_or(|&(_, last)| last != v) {
        col.push((row, v));
    }
}

/// Sends one entity's columns: its rows, and the columns of a range of them.
pub(super) type Send<'a> = dyn Fn(
        &str,
        &[usize],
        &dyn Fn(std::ops::Range<usize>) -> rerun::SerializationResult<Cols>,
    ) -> Result<()>
    + 'a;

/// Columns of one chunk.
pub(super) type Cols = Box<dyn Iterator<Item = rerun::SerializedComponentColumn>>;

/// Sends an entity's translation at each of `rows` (`positions[i]` at `rows[i]`).
pub(super) fn send_translations(
    send: &Send<'_>,
    entity: &str,
    rows: &[usize],
    positions: &[[f32; 3]],
) -> Result<()> {
    send(entity, rows, &|r| {
        boxed(
            Transform3D::update_fields()
                .with_many_translation(positions[r].iter().copied())
                .columns_of_unit_batches(),
        )
    })
}

/// Sends a heading arrow's vector at each of `rows`.
pub(super) fn send_headings(
    send: &Send<'_>,
    entity: &str,
    rows: &[usize],
    vectors: &[[f32; 2]],
) -> Result<()> {
    send(entity, rows, &|r| {
        boxed(
            Arrows2D::update_fields()
                .with_vectors(vectors[r].iter().copied())
                .columns_of_unit_batches(),
        )
    })
}

/// The columns of a serialisation, boxed.
pub(super) fn boxed<I: Iterator<Item = rerun::SerializedComponentColumn> + 'static>(
    r: rerun::SerializationResult<I>,
) -> rerun::SerializationResult<Cols> {
    r.map(|i| Box::new(i) as Cols)
}

impl EpisodeColumns {
    /// A new row: state `t` of episode `episode`, at `first_eval_step + t`.
    pub(super) fn push_time(
        &mut self,
        exp: &Experiment,
        episode: usize,
        t: usize,
        first_eval_step: i64,
    ) -> usize {
        self.time.push(StepTime {
            episode: episode as i64,
            sim_time_s: t as f64 * exp.scenario.dynamics.dt_s,
            eval_step: first_eval_step + t as i64,
        });
        self.time.len() - 1
    }

    pub(super) fn push(&mut self, exp: &Experiment, ep: &Episode, first_eval_step: i64) {
        let tr = &ep.trajectory;
        let n_int = tr.intruder_count;
        let sep = exp.scenario.safety.separation_m;
        for (t, own) in tr.ownship.iter().enumerate() {
            let row = self.push_time(exp, ep.metrics.index, t, first_eval_step);
            if t == 0 {
                self.intruders_of_episode(n_int, row);
            }
            self.ownship.push([own[0], own[1], 0.0]);
            self.heading
                .push([own[2].cos() * 120.0, own[2].sin() * 120.0]);
            changed(&mut self.radius, row, t, own[3].max(4.0));
            changed(&mut self.conflict, row, t, tr.conflict[t]);
            for j in 0..n_int {
                let q = tr.intruders[t * n_int + j];
                self.intruder_at(j, row, q);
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

impl Recorder {
    /// Sets the evaluation timelines to state `t` of episode `episode`.
    pub(super) fn at(&self, exp: &Experiment, episode: usize, t: usize) {
        self.at_row(StepTime {
            episode: episode as i64,
            sim_time_s: t as f64 * exp.scenario.dynamics.dt_s,
            eval_step: self.eval_step + t as i64,
        });
    }

    /// Sets the evaluation timelines to a recorded row's time.
    pub(super) fn at_row(&self, t: StepTime) {
        self.rec.reset_time();
        self.rec.set_time_sequence("episode", t.episode);
        self.rec.set_duration_secs("sim_time", t.sim_time_s);
        self.rec.set_time_sequence("eval_step", t.eval_step);
    }

    /// What an episode logs once: at its first step its paths and the aircraft's shapes, at
    /// its last its outcome.
    pub(super) fn log_episode_rows(&self, exp: &Experiment, ep: &Episode) -> Result<()> {
        let tr = &ep.trajectory;
        let n = tr.ownship.len();
        if n == 0 {
            return Ok(());
        }
        let n_int = tr.intruder_count;
        let at = |t: usize| self.at(exp, ep.metrics.index, t);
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
        for j in 0..n_int {
            // (Intruders beyond the file's list — a randomised count — are drawn as its last.)
            let radius = exp
                .scenario
                .intruders
                .get(j)
                .or(exp.scenario.intruders.last())
                .map_or(exp.scenario.dynamics.initial_speed_mps, |s| s.speed_mps)
                as f32;
            let (colour, label) = (rgba(BLACK), format!("{}", j + 1));
            self.check(
                self.rec.log(
                    format!("map/intruders/{}/body", j + 1),
                    &Points2D::new([[0.0f32, 0.0]])
                        .with_radii([radius.max(4.0)])
                        .with_colors([colour])
                        .with_labels([label]),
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
    pub(super) fn send_episode_columns(&self, c: &EpisodeColumns) -> Result<()> {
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
        // The single ownship's rows (none in a multi-agent recording).
        let own: Vec<usize> = (0..c.ownship.len()).collect();
        let color = |red: bool| rgba(if red { RED } else { BLUE });
        self.send_aircraft_columns(c, &send)?;

        // Every step: where the aircraft are and where the ownship heads.
        send_translations(&send, "map/ownship", &own, &c.ownship)?;
        send_headings(&send, "map/ownship/heading", &own, &c.heading)?;
        for (j, col) in c.intruders.iter().enumerate() {
            let entity = format!("map/intruders/{}", j + 1);
            send_translations(&send, &entity, &col.rows, &col.position)?;
            for &row in &col.absent {
                self.at_row(c.time[row]);
                self.check(self.rec.log(entity.as_str(), &rerun::Clear::recursive()))?;
            }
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
}
