//! The comparison table: statistics over seeds per variant, and its Markdown and CSV forms,
//! both written from one list of columns.

use crate::app::study::{ComparePlan, RunResult, Variant};
use crate::protocol::summary::{MIN_SEPARATION, PATH_RATIO, TIME_TO_GOAL};
use crate::protocol::{mean_sd, wilson_interval};

/// One table row per variant: means over its seeds.
pub struct Row {
    /// Variant name.
    pub variant: String,
    /// Its overrides, `;`-separated (`(none)` for the unchanged experiment).
    pub overrides: String,
    /// Seeds that ran.
    pub seeds: usize,
    /// Success rate on the protocol: mean and sd over seeds.
    pub success: (f64, f64),
    /// Lowest and highest success rate of a seed.
    pub success_range: (f64, f64),
    /// Wilson 95 % interval of the success rate of all seeds' episodes pooled.
    pub success_interval: [f64; 2],
    /// Episodes with a conflict.
    pub conflict_episodes: f64,
    /// 5th percentile of the per-episode minimum separation (m).
    pub min_sep_p5: f64,
    /// Mean path length over straight-line distance.
    pub path_ratio: f64,
    /// Mean time to goal of successful episodes (s).
    pub time_to_goal_s: f64,
    /// Heading change per step, mean and p95 (degrees; [`crate::protocol::Smoothness`]).
    pub turn_deg: (f64, f64),
    /// Speed change per step, mean and p95 (m/s).
    pub speed_change_mps: (f64, f64),
    /// Wall time per run (s).
    pub wall_time_s: f64,
}

fn rates(rs: &[&RunResult]) -> Vec<f64> {
    rs.iter().map(|r| r.eval.success_rate).collect()
}

/// The rows of `results`, one per variant in order.
pub fn table(results: &[RunResult], variants: &[Variant]) -> Vec<Row> {
    variants
        .iter()
        .map(|v| {
            let rs: Vec<&RunResult> = results.iter().filter(|r| r.variant == v.name).collect();
            let mean = |g: &dyn Fn(&RunResult) -> Option<f64>| {
                let xs: Vec<f64> = rs.iter().filter_map(|r| g(r)).collect();
                if xs.is_empty() {
                    f64::NAN
                } else {
                    mean_sd(&xs).0
                }
            };
            Row {
                variant: v.name.clone(),
                overrides: if v.set.is_empty() {
                    "(none)".to_string()
                } else {
                    v.set.join("; ")
                },
                seeds: rs.len(),
                success: mean_sd(&rates(&rs)),
                success_range: rates(&rs)
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
                        (lo.min(x), hi.max(x))
                    }),
                success_interval: wilson_interval(
                    rs.iter().map(|r| r.eval.successes).sum(),
                    rs.iter().map(|r| r.eval.episodes).sum(),
                ),
                conflict_episodes: mean(&|r| Some(r.eval.conflict_episodes as f64)),
                min_sep_p5: mean(&|r| r.eval.spread(MIN_SEPARATION).map(|s| s.p5 as f64)),
                path_ratio: mean(&|r| r.eval.spread(PATH_RATIO).map(|s| s.mean as f64)),
                time_to_goal_s: mean(&|r| r.eval.spread(TIME_TO_GOAL).map(|s| s.mean as f64)),
                turn_deg: (
                    mean(&|r| r.eval.smoothness.map(|m| m.turn_deg.mean)),
                    mean(&|r| r.eval.smoothness.map(|m| m.turn_deg.p95)),
                ),
                speed_change_mps: (
                    mean(&|r| r.eval.smoothness.map(|m| m.speed_change_mps.mean)),
                    mean(&|r| r.eval.smoothness.map(|m| m.speed_change_mps.p95)),
                ),
                wall_time_s: mean(&|r| Some(r.wall_time_s)),
            }
        })
        .collect()
}

/// A column: Markdown header, CSV header(s) and cells.
struct Column {
    md: &'static str,
    md_cell: fn(&Row) -> String,
    csv: &'static [&'static str],
    csv_cells: fn(&Row) -> Vec<String>,
}

const COLUMNS: &[Column] = &[
    Column {
        md: "variant",
        md_cell: |r| r.variant.clone(),
        csv: &["variant"],
        csv_cells: |r| vec![r.variant.clone()],
    },
    Column {
        md: "overrides",
        md_cell: |r| format!("`{}`", r.overrides),
        csv: &["overrides"],
        csv_cells: |r| vec![r.overrides.clone()],
    },
    Column {
        md: "seeds",
        md_cell: |r| r.seeds.to_string(),
        csv: &["seeds"],
        csv_cells: |r| vec![r.seeds.to_string()],
    },
    Column {
        md: "success (mean ± sd)",
        md_cell: |r| format!("{:.3} ± {:.3}", r.success.0, r.success.1),
        csv: &["success_mean", "success_sd"],
        csv_cells: |r| vec![r.success.0.to_string(), r.success.1.to_string()],
    },
    Column {
        md: "success min–max",
        md_cell: |r| format!("{:.3}–{:.3}", r.success_range.0, r.success_range.1),
        csv: &["success_min", "success_max"],
        csv_cells: |r| vec![r.success_range.0.to_string(), r.success_range.1.to_string()],
    },
    Column {
        md: "pooled success, Wilson 95 %",
        md_cell: |r| {
            format!(
                "[{:.3}, {:.3}]",
                r.success_interval[0], r.success_interval[1]
            )
        },
        csv: &["success_pooled_lo", "success_pooled_hi"],
        csv_cells: |r| {
            vec![
                r.success_interval[0].to_string(),
                r.success_interval[1].to_string(),
            ]
        },
    },
    Column {
        md: "conflict episodes",
        md_cell: |r| format!("{:.1}", r.conflict_episodes),
        csv: &["conflict_episodes"],
        csv_cells: |r| vec![r.conflict_episodes.to_string()],
    },
    Column {
        md: "min separation p5 (m)",
        md_cell: |r| format!("{:.1}", r.min_sep_p5),
        csv: &["min_separation_p5_m"],
        csv_cells: |r| vec![r.min_sep_p5.to_string()],
    },
    Column {
        md: "path / straight",
        md_cell: |r| format!("{:.3}", r.path_ratio),
        csv: &["path_ratio"],
        csv_cells: |r| vec![r.path_ratio.to_string()],
    },
    Column {
        md: "time to goal (s)",
        md_cell: |r| format!("{:.1}", r.time_to_goal_s),
        csv: &["time_to_goal_s"],
        csv_cells: |r| vec![r.time_to_goal_s.to_string()],
    },
    Column {
        md: "turn / step: mean, p95 (°)",
        md_cell: |r| format!("{:.2}, {:.2}", r.turn_deg.0, r.turn_deg.1),
        csv: &["turn_mean_deg", "turn_p95_deg"],
        csv_cells: |r| vec![r.turn_deg.0.to_string(), r.turn_deg.1.to_string()],
    },
    Column {
        md: "speed change / step: mean, p95 (m/s)",
        md_cell: |r| format!("{:.2}, {:.2}", r.speed_change_mps.0, r.speed_change_mps.1),
        csv: &["speed_change_mean_mps", "speed_change_p95_mps"],
        csv_cells: |r| {
            vec![
                r.speed_change_mps.0.to_string(),
                r.speed_change_mps.1.to_string(),
            ]
        },
    },
    Column {
        md: "wall time per run (s)",
        md_cell: |r| format!("{:.0}", r.wall_time_s),
        csv: &["wall_time_s"],
        csv_cells: |r| vec![r.wall_time_s.to_string()],
    },
];

/// `comparison.md`.
pub fn markdown(plan: &ComparePlan, episodes: usize, rows: &[Row]) -> String {
    let md = format!(
        "# {}: {} variants × {} seeds ({})\n\nScores from the protocol ({episodes} episodes, the same evaluation seeds for every run), never from the training reward.\n\n",
        plan.experiment,
        plan.variants.len(),
        plan.seeds.len(),
        crate::app::jobs::seed_list(&plan.seeds),
    );
    let header: Vec<&str> = COLUMNS.iter().map(|c| c.md).collect();
    let mut table = crate::app::table::Markdown::new(&header);
    for r in rows {
        table.row(COLUMNS.iter().map(|c| (c.md_cell)(r)).collect());
    }
    md + &table.render()
}

/// `comparison.csv`.
pub fn csv(rows: &[Row]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(COLUMNS.iter().flat_map(|c| c.csv.iter().copied()))
        .expect("in-memory CSV");
    for r in rows {
        w.write_record(COLUMNS.iter().flat_map(|c| (c.csv_cells)(r)))
            .expect("in-memory CSV");
    }
    String::from_utf8(w.into_inner().expect("in-memory CSV")).expect("UTF-8 CSV")
}
