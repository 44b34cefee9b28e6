//! `workbench compare` through the built binary: a tiny 2 variants × 2 seeds comparison,
//! its table and files, and re-runs that skip finished runs and resume unfinished ones.

mod common;

use common::workbench;

use std::path::Path;
use std::process::Output;

fn compare(out: &Path, extra: &[&str]) -> Output {
    compare_variants(
        &["paper", "no_arctan:reward.c_1=0.0,ppo.ent_coef=0.01"],
        "2",
        out,
        extra,
    )
}

/// A tiny `compare` of `moving_stochastic`'s `variants` over `seeds` seeds: 1,024 steps per
/// run on the short schedule, 10 test episodes.
fn compare_variants(variants: &[&str], seeds: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["-q", "compare", "moving_stochastic"];
    for v in variants {
        args.extend(["--variant", v]);
    }
    args.extend([
        "--seeds",
        seeds,
        "--steps",
        "1024",
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "evaluation.protocol.episodes=10",
    ]);
    args.extend(common::short_set_args());
    args.extend_from_slice(extra);
    workbench(&args)
}

#[test]
fn tiny_compare_writes_its_table_and_skips_finished_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let o = compare(&out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("4 runs trained, 0 already complete"),
        "{stdout}"
    );

    for f in [
        "comparison.md",
        "comparison.csv",
        "reward_curves.png",
        "success_min_separation.png",
        "comparison.rrd",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    for v in ["paper", "no_arctan"] {
        for s in [1, 2] {
            common::assert_complete_run(&out.join(v).join(format!("seed{s}")));
        }
    }
    // The variant's overrides reached its runs, and only its runs.
    let cfg = std::fs::read_to_string(out.join("no_arctan/seed1/config.toml")).unwrap();
    assert!(
        cfg.contains("c_1 = 0.0") && cfg.contains("ent_coef = 0.01"),
        "{cfg}"
    );
    let cfg = std::fs::read_to_string(out.join("paper/seed2/config.toml")).unwrap();
    assert!(cfg.contains("c_1 = 17.0"));

    let csv = std::fs::read_to_string(out.join("comparison.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(rows[0].starts_with("variant,overrides,seeds,success_mean,success_sd"));
    assert!(rows[1].starts_with("paper,") && rows[2].starts_with("no_arctan,"));
    // Success is the protocol's: the mean of the two runs' eval summaries.
    let rate = |v: &str, s: u32| -> f64 {
        let t = std::fs::read_to_string(out.join(v).join(format!("seed{s}/eval_summary.json")))
            .unwrap();
        serde_json::from_str::<serde_json::Value>(&t).unwrap()["success_rate"]
            .as_f64()
            .unwrap()
    };
    let mean: f64 = rows[2].split(',').nth(3).unwrap().parse().unwrap();
    assert!((mean - (rate("no_arctan", 1) + rate("no_arctan", 2)) / 2.0).abs() < 1e-9);
    let md = std::fs::read_to_string(out.join("comparison.md")).unwrap();
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| paper") || l.starts_with("| no_arctan"))
            .count(),
        2
    );

    // Same command again: nothing trains, the checkpoints are untouched.
    let ckpt = out.join("paper/seed1/checkpoint.ckpt");
    let before = std::fs::metadata(&ckpt).unwrap().modified().unwrap();
    let o = compare(&out, &[]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("0 runs trained, 4 already complete"));
    assert_eq!(
        std::fs::metadata(&ckpt).unwrap().modified().unwrap(),
        before
    );

    // An unfinished run (checkpoint, no completed summary) is resumed, not restarted: its
    // training log (wall-clock columns included) stays as it was.
    let train_log = out.join("no_arctan/seed2/train_log.csv");
    let rows_before = std::fs::read_to_string(&train_log).unwrap();
    std::fs::remove_file(out.join("no_arctan/seed2/run_summary.json")).unwrap();
    let o = compare(&out, &[]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("1 runs trained, 3 already complete"));
    let log = std::fs::read_to_string(out.join("no_arctan/seed2.log")).unwrap();
    assert!(!log.contains("error"), "{log}");
    assert!(out.join("no_arctan/seed2/run_summary.json").is_file());
    assert_eq!(std::fs::read_to_string(&train_log).unwrap(), rows_before);
}

#[test]
fn bad_variants_stop_before_any_training() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    for (spec, needle) in [
        ("x:reward.c_gg=1", "unknown field `c_gg`"),
        ("x:reward.c_g=abc", "invalid type"),
        ("x:name=\"other\"", "not its name"),
        ("bad name:reward.c_g=1", "variant name"),
    ] {
        let o = workbench(&[
            "compare",
            "moving_stochastic",
            "--variant",
            "ok",
            "--variant",
            spec,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{spec}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{spec}: {err}");
        assert!(!out.join("ok").exists(), "{spec}: nothing trained");
    }
    let o = workbench(&[
        "compare",
        "moving_stochastic",
        "--variant",
        "a",
        "--variant",
        "a",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    // Every shipped variants file is valid.
    for entry in
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/variants"))
            .unwrap()
    {
        let path = entry.unwrap().path();
        let (exp, base, variants) = workbench::app::study::read_variants_file(&path).unwrap();
        assert!(variants.len() >= 2, "{}", path.display());
        for v in &variants {
            let mut set = base.clone();
            set.extend(v.set.iter().cloned());
            workbench::experiment::load(
                &exp,
                &Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments"),
                &set,
            )
            .unwrap_or_else(|e| panic!("{} / {}: {e}", path.display(), v.name));
        }
    }
}

#[test]
fn run_seeds_is_a_study_of_one_configuration() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    let mut args = vec![
        "-q",
        "run",
        "static_circle",
        "--seeds",
        "2,5",
        "--steps",
        "1024",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "evaluation.protocol.spacing_m=1000",
    ];
    args.extend(common::short_set_args());
    let o = workbench(&args);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("2 runs trained, 0 already complete"),
        "{stdout}"
    );
    for s in [2, 5] {
        common::assert_complete_run(&out.join(format!("seed{s}")));
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(format!("seed{s}/run_summary.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["seed"], s);
    }
    assert!(!out.join("seed1").exists());
    let csv = std::fs::read_to_string(out.join("comparison.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    assert!(
        csv.lines().nth(1).unwrap().starts_with("static_circle,"),
        "{csv}"
    );
    // The dry run of the same study: everything complete, nothing to run.
    args.push("--dry-run");
    let o = workbench(&args);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("2 complete already; 0 to train"),
        "{stdout}"
    );
}

#[test]
fn variants_that_switch_the_algorithm_share_one_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("algorithms");
    let o = compare_variants(
        &[
            "ppo",
            "lag:algorithm.kind=\"ppo_lagrangian\",reward.conflict=0",
            "sac:algorithm.kind=\"sac\",network.hidden=[32,32],algorithm.sac.batch_size=32,algorithm.sac.iteration_steps=200",
        ],
        "1",
        &out,
        &[],
    );
    assert!(o.status.success(), "{}", common::stderr(&o));
    let csv = std::fs::read_to_string(out.join("comparison.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 4, "{csv}");
    for (row, v, kind) in [
        (rows[1], "ppo", "ppo"),
        (rows[2], "lag", "ppo_lagrangian"),
        (rows[3], "sac", "sac"),
    ] {
        assert!(row.starts_with(&format!("{v},")), "{row}");
        let run = out.join(v).join("seed1");
        common::assert_complete_run(&run);
        let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(cfg.contains(&format!("kind = \"{kind}\"")), "{v}: {cfg}");
        // Each run's log has the core columns, then its algorithm's own.
        let log = std::fs::read_to_string(run.join("train_log.csv")).unwrap();
        let header = log.lines().next().unwrap();
        assert!(header.contains("conflict_steps"), "{header}");
        let own = match kind {
            "sac" => "qf_loss",
            "ppo_lagrangian" => "lagrange_multiplier",
            _ => "approx_kl",
        };
        assert!(header.contains(own), "{v}: {header}");
    }
    for f in ["reward_curves.png", "comparison.rrd", "comparison.md"] {
        assert!(out.join(f).is_file(), "{f}");
    }
}
