//! The shipped reference runs: `experiments/trained/<experiment>/seed<k>/` (PPO, three seeds
//! per paper case) and `experiments/trained/<experiment>/<algorithm>/seed<k>/` for every
//! other registered algorithm, each trained by `workbench run <experiment> --seed <k>
//! --test-curve` from the experiment file as it is now (another algorithm's with the `--set`
//! overrides its folder's `overrides.toml` lists, the algorithm's kind first),
//! each with its final and its best-validation policy. The fast tests
//! check that the files say so and that the first iterations retrain bit for bit; the slow
//! one (`slow_` prefix) re-scores every policy with its protocol.

mod common;

use std::path::{Path, PathBuf};

use workbench::agents::log::{csv_columns, to_csv};
use workbench::agents::{ALGORITHMS, AlgorithmKind};
use workbench::app::run_dir::{
    RunDir, Status, shipped_overrides, shipped_policy, shipped_runs, shipped_runs_of,
};
use workbench::experiment::BUILTIN;
use workbench::protocol::{Summary, evaluate};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/trained")
}

/// Every experiment with shipped runs: the paper cases, then the other experiment files
/// of `experiments/` with a folder under `experiments/trained/` (the `<case>_robust` ones).
fn shipped_experiments() -> Vec<String> {
    let mut names: Vec<String> = BUILTIN.iter().map(|(n, _)| n.to_string()).collect();
    let mut others: Vec<String> = std::fs::read_dir(root())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !names.contains(n))
        .collect();
    others.sort();
    names.extend(others);
    names
}

/// Every shipped experiment's seed runs of every algorithm.
fn all_runs() -> Vec<(String, AlgorithmKind, RunDir)> {
    shipped_experiments()
        .into_iter()
        .flat_map(|name| {
            ALGORITHMS
                .iter()
                .flat_map(|a| {
                    shipped_runs_of(&root(), &name, a.kind)
                        .into_iter()
                        .map(|r| (name.clone(), a.kind, r))
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The experiment as its file defines it now with the overrides the shipped runs of `kind`
/// were trained with (none for PPO; `overrides.toml` beside another algorithm's seeds).
fn current(name: &str, kind: AlgorithmKind) -> std::sync::Arc<workbench::experiment::Experiment> {
    let set = shipped_overrides(&root(), name, kind).unwrap();
    let set: Vec<&str> = set.iter().map(String::as_str).collect();
    let exp = common::exp(name, &set);
    assert_eq!(exp.kind(), kind, "{name}: the overrides name the algorithm");
    exp
}

/// One shipped run: complete, at its file's budget, trained from the file as it is now (with
/// `kind`'s overrides), both policies present and scored as its summaries say.
fn check_run(name: &str, kind: AlgorithmKind, r: &RunDir) {
    let now = current(name, kind);
    let at = r.path().display().to_string();
    let s = r.read_summary().unwrap();
    assert_eq!(s.status, Status::Completed, "{at}");
    assert_eq!(s.steps, r.read_log().unwrap().last().unwrap().step, "{at}");
    assert!(
        s.steps >= now.run.total_timesteps,
        "{at}: the file's budget"
    );
    // The command beside the README row: the file as it is now. The update thread count
    // changes speed only; the paper count is metadata added to the files.
    let mut stored = r.read_experiment().unwrap();
    stored.run.threads = now.run.threads;
    std::sync::Arc::make_mut(&mut stored.scenario)
        .evaluation
        .paper_successes = now.scenario.evaluation.paper_successes;
    assert_eq!(&stored, now.as_ref(), "{at}: trained from the current file");
    assert!(r.has_checkpoint() && r.best_checkpoint().is_file(), "{at}");
    let evals = r.read_eval_log().unwrap();
    assert!(
        evals.iter().all(|e| e.test_successes.is_some()),
        "{at}: trained with --test-curve"
    );
    assert_eq!(r.read_eval().unwrap().successes, s.eval_successes.unwrap());
    assert!(
        r.read_eval().unwrap().smoothness.is_some(),
        "{at}: the summary reports the smoothness (re-shipped by `reship_every_shipped_summary`)"
    );
    let best = r.read_eval_best().unwrap().expect("eval_best_summary.json");
    assert_eq!(Some(best.successes), s.best_eval_successes, "{at}");
}

#[test]
fn every_paper_case_ships_three_complete_seed_runs_of_its_current_file() {
    for (name, _) in BUILTIN {
        let runs = shipped_runs(&root(), name);
        let seeds: Vec<u64> = runs
            .iter()
            .map(|r| r.read_summary().unwrap().seed)
            .collect();
        assert_eq!(seeds, [1, 2, 3], "{name}: seeds 1, 2, 3 shipped");
        let default = shipped_policy(&root(), name).unwrap();
        assert_eq!(
            default.path(),
            runs[0].path(),
            "{name}: `eval` defaults to seed 1"
        );
    }
    // The robust experiments ship like the paper rows (docs/src/results-robust.md).
    for name in workbench::app::results::ROBUST_EXPERIMENTS {
        let seeds: Vec<u64> = shipped_runs(&root(), name)
            .iter()
            .map(|r| r.read_summary().unwrap().seed)
            .collect();
        assert_eq!(seeds, [1, 2, 3], "{name}: seeds 1, 2, 3 shipped");
    }
    // Every shipped run of every algorithm, of every experiment with a folder here.
    let all = all_runs();
    assert!(all.len() >= 3 * BUILTIN.len());
    for (name, kind, r) in &all {
        check_run(name, *kind, r);
    }
}

/// Bit for bit on every CPU: the update's and the rollout's matrix products sum each
/// element in one fixed order whatever the instruction set (`src/agents/nn/kernels/`), so
/// a run trained on an AVX-512 machine retrains to the same bits on an AVX2-only one.
/// SAC's shipped runs are checked over their first iteration (1,000 vector steps, ~1,000
/// gradient steps of its 2×256 networks: about 5 s each); the others over four.
#[test]
fn the_first_iterations_of_every_shipped_run_retrain_bit_for_bit() {
    for (name, kind, r) in all_runs() {
        let iterations = match kind {
            AlgorithmKind::Sac => 1,
            AlgorithmKind::Ppo | AlgorithmKind::PpoLagrangian | AlgorithmKind::Mappo => 4,
        };
        let exp = current(&name, kind);
        let seed = r.read_summary().unwrap().seed;
        let mut t = workbench::agents::new_trainer(&exp.train_setup(), seed).unwrap();
        // The columns the shipped log was written with (a newer build may log more).
        let columns = csv_columns(&std::fs::read_to_string(r.log()).unwrap());
        let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
        let shipped: Vec<_> = r.read_log().unwrap()[..iterations]
            .iter()
            .map(|row| row.clone().without_wall_clock())
            .collect();
        let fresh: Vec<_> = (0..iterations)
            .map(|_| t.iterate().unwrap().without_wall_clock().only(&columns))
            .collect();
        assert_eq!(
            to_csv(&fresh),
            to_csv(&shipped),
            "{}: the training log differs from a fresh run of its command",
            r.path().display()
        );
    }
}

fn same_scores(now: &Summary, recorded: &Summary, what: &str) {
    assert_eq!(now.episodes, recorded.episodes, "{what}: same protocol");
    assert_eq!(
        (now.successes, now.conflict_episodes, now.conflict_steps),
        (
            recorded.successes,
            recorded.conflict_episodes,
            recorded.conflict_steps
        ),
        "{what}: successes, conflict episodes and steps as recorded"
    );
    for (a, b) in now.per_episode.iter().zip(&recorded.per_episode) {
        // Both through one JSON write and read, as the recorded one was (serde_json's
        // default float parsing may move the 17th digit of an f64).
        let a: workbench::protocol::EpisodeMetrics =
            serde_json::from_str(&serde_json::to_string(a).unwrap()).unwrap();
        let (ja, jb) = (
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(b).unwrap(),
        );
        assert_eq!(ja, jb, "{what}: episode {}", a.index);
    }
    // The per-step smoothness, where the recorded summary has it.
    if recorded.smoothness.is_some() {
        let json = |s: &Summary| serde_json::to_string(&s.smoothness).unwrap();
        let again: Summary = serde_json::from_str(&serde_json::to_string(now).unwrap()).unwrap();
        assert_eq!(
            json(&again),
            json(recorded),
            "{what}: smoothness as recorded"
        );
    }
}

#[test]
fn slow_every_shipped_policy_scores_as_recorded() {
    for (name, kind, r) in all_runs() {
        let exp = current(&name, kind);
        let at = r.path().display().to_string();
        let (mut last, header, _) =
            workbench::agents::load_policy(&r.checkpoint(), &exp.scenario).unwrap();
        assert_eq!(header.algorithm, kind.name(), "{at}");
        same_scores(&evaluate(&exp, &mut last).0, &r.read_eval().unwrap(), &at);
        let (mut best, _, _) =
            workbench::agents::load_policy(&r.best_checkpoint(), &exp.scenario).unwrap();
        let recorded = r.read_eval_best().unwrap().unwrap();
        same_scores(
            &evaluate(&exp, &mut best).0,
            &recorded,
            &format!("{at} best"),
        );
    }
}

/// Re-ships every shipped run's two evaluation summaries in the current format, run on
/// purpose when the summary gains a measurement (`cargo test --release --test shipped --
/// --ignored reship`): each policy is flown again on its protocol, its scores and every
/// recorded field are checked unchanged, and the summary is written again with the new
/// fields (today: `smoothness`).
#[test]
#[ignore = "rewrites experiments/trained/*/eval*_summary.json; run on purpose"]
fn reship_every_shipped_summary() {
    for (name, kind, r) in all_runs() {
        let exp = current(&name, kind);
        let at = r.path().display().to_string();
        let targets = [
            (r.checkpoint(), r.eval_summary(), r.read_eval().unwrap()),
            (
                r.best_checkpoint(),
                r.eval_best(),
                r.read_eval_best().unwrap().unwrap(),
            ),
        ];
        for (checkpoint, path, recorded) in targets {
            let (mut policy, _, _) =
                workbench::agents::load_policy(&checkpoint, &exp.scenario).unwrap();
            let mut now = evaluate(&exp, &mut policy).0;
            same_scores(&now, &recorded, &at);
            now.policy = recorded.policy.clone();
            // Every field recorded before is as recorded (through one JSON round trip).
            let fresh: serde_json::Value =
                serde_json::from_str(&serde_json::to_string(&now).unwrap()).unwrap();
            let old: serde_json::Value =
                serde_json::from_str(&serde_json::to_string(&recorded).unwrap()).unwrap();
            for (k, v) in old.as_object().unwrap() {
                assert_eq!(&fresh[k], v, "{at}: {k}");
            }
            workbench::atomic::write_json(&path, &now).unwrap();
        }
    }
}
