//! The outcome overview shown on every timeline: every test path, the minimum-separation
//! figure and the how-to text.

use super::*;

impl Recorder {
    /// What the evaluation shows at first open, whatever the timeline (static data): every
    /// test trajectory on the map (successes blue, failures red), the paper's Fig. 9 / 11 /
    /// 12 — each episode's minimum separation against the experiment's yardstick — and a
    /// text saying how to replay one episode.
    pub(super) fn log_overview(&self, exp: &Experiment, episodes: &[Episode]) -> Result<()> {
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
             the episode number, then scrub `sim_time`). {who}\n\n\
             The training curves live on the `step` timeline.",
            who = if exp.scenario.is_multi() {
                "Every aircraft is a disc in its own colour (radius = speed, labelled \
                 `aircraft <k>`, its controller named where it is not a learner) with a ring of \
                 half the separation standard — two rings touching are at the standard — that \
                 turns red while the aircraft is in conflict; an aircraft leaves the map when it \
                 leaves the airspace. Scripted intruders are black with their separation rings. \
                 The time series plot each aircraft's distance to its nearest hazard. The map's \
                 trajectories are every learning aircraft's (one per agent and episode)."
            } else {
                "The ownship is the blue disc (radius = speed, red while in conflict), \
                 intruders are black with their separation rings."
            },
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
}
