//! `workbench results`: the time to the paper's level read from a test curve, and the blocks
//! of the results page and the README that the tables replace.

mod common;

use workbench::app::eval_log::EvalRow;
use workbench::app::results::{
    DEFAULT_FILES, MARKERS, SUMMARY_MARKERS, Tables, ToPaper, time_to_paper, update,
};

fn row(step: u64, wall: f64, test: Option<(usize, f64)>) -> EvalRow {
    EvalRow {
        step,
        wall_time_s: wall,
        episodes: 100,
        successes: 90,
        success_rate: 0.9,
        conflict_episodes: 10,
        min_separation_p5_m: None,
        path_ratio: None,
        mean_return: 0.0,
        test_successes: test.map(|t| t.0),
        test_episodes: test.map(|_| 160),
        test_time_s: test.map(|t| t.1),
    }
}

#[test]
fn the_paper_level_is_the_first_test_point_at_its_count_in_the_runs_own_time() {
    let rows = [
        row(100_000, 10.0, Some((150, 1.0))),
        row(200_000, 21.0, Some((159, 2.0))),
        row(300_000, 33.0, Some((160, 3.0))),
        row(400_000, 40.0, Some((158, 1.0))),
        row(500_000, 50.0, Some((160, 1.0))),
    ];
    // Reached at the third point; 33 s of wall clock, of which 1 + 2 + 3 s were test runs.
    let at = |step, s| ToPaper::At {
        step,
        training_s: Some(s),
    };
    assert_eq!(time_to_paper(&rows, 160), at(300_000, 27.0));
    assert_eq!(time_to_paper(&rows, 159), at(200_000, 18.0));
    assert_eq!(time_to_paper(&rows, 161), ToPaper::NotReached);
}

#[test]
fn a_log_without_a_test_curve_has_no_time_to_the_paper_level() {
    let rows = [row(100_000, 10.0, None), row(200_000, 20.0, None)];
    assert_eq!(time_to_paper(&rows, 160), ToPaper::NoCurve);
    assert_eq!(time_to_paper(&[], 160), ToPaper::NoCurve);
}

#[test]
fn a_test_curve_without_its_times_reports_the_step_only() {
    let mut rows = [row(100_000, 10.0, Some((160, 1.0)))];
    rows[0].test_time_s = None;
    assert_eq!(
        time_to_paper(&rows, 160),
        ToPaper::At {
            step: 100_000,
            training_s: None
        }
    );
}

fn tables() -> Tables {
    Tables {
        full: "| a |\n".into(),
        summary: "| s |\n".into(),
        algorithms: "| g |\n".into(),
        multi: "| m |\n".into(),
    }
}

#[test]
fn the_tables_replace_only_the_text_between_their_markers() {
    let (m, s) = (MARKERS, SUMMARY_MARKERS);
    let page = format!("intro\n{}\nold table\n{}\noutro\n", m[0], m[1]);
    let new = update(&page, &tables()).unwrap();
    assert_eq!(new, format!("intro\n{}\n| a |\n{}\noutro\n", m[0], m[1]));
    assert_eq!(update(&new, &tables()).unwrap(), new, "idempotent");
    let readme = format!("a\n{}\nold\n{}\nb\n", s[0], s[1]);
    let new = update(&readme, &tables()).unwrap();
    assert_eq!(new, format!("a\n{}\n| s |\n{}\nb\n", s[0], s[1]));
    let both = format!("{}\nx\n{}\n--\n{}\ny\n{}\n", m[0], m[1], s[0], s[1]);
    assert_eq!(
        update(&both, &tables()).unwrap(),
        format!("{}\n| a |\n{}\n--\n{}\n| s |\n{}\n", m[0], m[1], s[0], s[1])
    );
    let g = workbench::app::results::ALGORITHM_MARKERS;
    let study = format!("{}\nold\n{}\nrest\n", g[0], g[1]);
    assert_eq!(
        update(&study, &tables()).unwrap(),
        format!("{}\n| g |\n{}\nrest\n", g[0], g[1])
    );
    assert!(update("no markers here", &tables()).is_none());
}

#[test]
fn slow_the_results_tables_are_what_workbench_results_prints_now() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let exps: Vec<_> = workbench::experiment::BUILTIN
        .iter()
        .map(|(name, _)| common::exp(name, &[]))
        .collect();
    let tables = workbench::app::results::markdown(&exps, &root.join("experiments/trained"))
        .expect("shipped runs read");
    let robust: Vec<_> = workbench::app::results::ROBUST_EXPERIMENTS
        .iter()
        .map(|name| common::exp(name, &[]))
        .collect();
    let robust_tables =
        workbench::app::results::markdown(&robust, &root.join("experiments/trained"))
            .expect("shipped robust runs read");
    let multi: Vec<_> = workbench::app::results::MULTI_EXPERIMENTS
        .iter()
        .map(|(name, _)| common::exp(name, &[]))
        .collect();
    let multi_tables = workbench::app::results::markdown(&multi, &root.join("experiments/trained"))
        .expect("shipped multi-agent runs read");
    let pages = DEFAULT_FILES.iter().map(|f| (*f, &tables)).chain([
        (workbench::app::results::ROBUST_PAGE, &robust_tables),
        (workbench::app::results::MULTI_PAGE, &multi_tables),
    ]);
    for (file, tables) in pages {
        let text = std::fs::read_to_string(root.join(file)).unwrap();
        let now = update(&text, tables).expect("the file has the results markers");
        assert!(
            now == text,
            "{file}'s results table is stale: run `workbench results --update`"
        );
    }
}
