//! The Slurm executor on a real cluster, through the built binary: a tiny comparison on
//! Slurm equals the local executor's, a second invocation submits nothing, and a task
//! requeued mid-training resumes from its checkpoint and finishes.
//!
//! They need a running cluster and `WORKBENCH_SLURM=1`: `.ci/run` starts a single-node
//! cluster with `.ci/slurm.sh start` and runs them. Without `WORKBENCH_SLURM` they say
//! that they did not run, on standard error; with it, a cluster that does not answer fails
//! them with the daemons' log lines.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use workbench::agents::log::metric;

/// Whether the cluster tests run; when they do not, says so.
fn cluster(test: &str) -> bool {
    if std::env::var_os("WORKBENCH_SLURM").is_some() {
        let o = Command::new("sinfo").args(["-h", "-o", "%T"]).output();
        match o {
            Ok(o) if o.status.success() => {}
            _ => panic!("WORKBENCH_SLURM is set but sinfo fails\n{}", daemon_logs()),
        }
        true
    } else {
        eprintln!(
            "{test}: NOT RUN — needs a Slurm cluster and WORKBENCH_SLURM=1 \
             (`.ci/slurm.sh start` starts a single-node one; .ci/run does)"
        );
        false
    }
}

/// The last lines of the CI cluster's daemon logs, for failure messages.
fn daemon_logs() -> String {
    let dir = std::env::var("SLURM_CI_DIR").unwrap_or_else(|_| "/tmp/workbench-slurm".into());
    let mut text = String::new();
    for f in ["slurmctld.log", "slurmd.log", "munged.log"] {
        let p = Path::new(&dir).join(f);
        if let Ok(t) = std::fs::read_to_string(&p) {
            let lines: Vec<&str> = t.lines().collect();
            text.push_str(&format!("--- {}\n", p.display()));
            for l in &lines[lines.len().saturating_sub(30)..] {
                text.push_str(l);
                text.push('\n');
            }
        }
    }
    text
}

fn workbench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("WORKBENCH_SLURM_POLL_S", "0.5")
        .output()
        .expect("binary runs")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {}\nstdout:\n{}\nstderr:\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
        daemon_logs()
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn compare(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "-q",
        "compare",
        "static_circle",
        "--variant",
        "paper",
        "--variant",
        "goal_term:reward.c_g=0.01",
        "--seeds",
        "2",
        "--steps",
        "1536",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "evaluation.protocol.spacing_m=1000",
        "--set",
        "ppo.eval_every=1024",
    ];
    args.extend(common::short_set_args());
    args.extend_from_slice(extra);
    workbench(&args)
}

/// The cells of a CSV file without the columns `drop` names (asserting there is one).
fn csv_without(path: &Path, drop: impl Fn(&str) -> bool) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let keep: Vec<usize> = (0..header.len()).filter(|&i| !drop(&header[i])).collect();
    assert!(keep.len() < header.len(), "no column to drop in {header:?}");
    let mut rows = vec![keep.iter().map(|&i| header[i].clone()).collect()];
    for rec in r.records() {
        let rec = rec.unwrap();
        rows.push(keep.iter().map(|&i| rec[i].to_string()).collect());
    }
    rows
}

/// A training log without its wall-clock columns.
fn log_without_wall_clock(path: &Path) -> Vec<Vec<String>> {
    csv_without(path, |h| metric(h).is_some_and(|m| m.wall_clock))
}

/// `comparison.csv` without its wall-time column.
fn table_without_wall_time(path: &Path) -> Vec<Vec<String>> {
    csv_without(path, |h| h.contains("wall"))
}

/// Releases requeued tasks from the hold Slurm puts them in (about two minutes,
/// reason `BeginTime`), once they have waited 3 s: released at once, a task can start
/// before its previous start is cleaned up and be killed ("job credential revoked").
#[derive(Default)]
struct Held {
    since: std::collections::HashMap<String, Instant>,
}

impl Held {
    /// Releases the tasks that waited long enough; whether any was released.
    fn release_waiting(&mut self) -> bool {
        let q = Command::new("squeue")
            .args(["--me", "-h", "-r", "-o", "%i|%T|%r"])
            .output()
            .unwrap();
        let mut released = false;
        for line in String::from_utf8_lossy(&q.stdout).lines() {
            let f: Vec<&str> = line.split('|').collect();
            if f.len() != 3 || f[1] != "PENDING" || f[2] != "BeginTime" {
                continue;
            }
            let since = *self
                .since
                .entry(f[0].to_string())
                .or_insert_with(Instant::now);
            if since.elapsed() >= Duration::from_secs(3) {
                let o = Command::new("scontrol")
                    .args(["update", &format!("jobid={}", f[0]), "StartTime=now"])
                    .output()
                    .unwrap();
                assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
                self.since.remove(f[0]);
                released = true;
            }
        }
        released
    }
}

fn submissions(out: &Path) -> usize {
    let t = std::fs::read_to_string(out.join("slurm/submissions.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&t).unwrap()["submissions"]
        .as_array()
        .unwrap()
        .len()
}

#[test]
fn slurm_compare_equals_local_and_a_second_invocation_submits_nothing() {
    if !cluster("slurm_compare_equals_local_and_a_second_invocation_submits_nothing") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let local = dir.path().join("local");
    let slurm = dir.path().join("slurm");
    ok(&compare(&local, &["--jobs", "2"]));

    // The dry run shows the plan and the batch script, and submits nothing.
    let plan = ok(&compare(&slurm, &["--executor", "slurm", "--dry-run"]));
    assert!(plan.contains("would submit one array of 4 tasks"), "{plan}");
    assert!(
        plan.contains("--array=0-3") && plan.contains("--signal=B:USR1@120"),
        "{plan}"
    );
    assert!(
        plan.contains("#!/bin/bash") && plan.contains("--continue"),
        "{plan}"
    );
    assert!(!slurm.join("slurm/submissions.json").exists());
    // --jobs caps the array's running tasks, as its help says.
    let capped = ok(&compare(
        &slurm,
        &["--executor", "slurm", "--dry-run", "--jobs", "2"],
    ));
    assert!(capped.contains("--array=0-3%2"), "{capped}");
    assert!(!slurm.join("slurm/submissions.json").exists());

    let stdout = ok(&compare(&slurm, &["--executor", "slurm", "--mem", "500M"]));
    assert!(
        stdout.contains("4 runs trained, 0 already complete"),
        "{stdout}"
    );
    assert_eq!(submissions(&slurm), 1);

    // Same table, same training logs, apart from the wall clock.
    assert_eq!(
        table_without_wall_time(&slurm.join("comparison.csv")),
        table_without_wall_time(&local.join("comparison.csv"))
    );
    for v in ["paper", "goal_term"] {
        for s in [1, 2] {
            let run = |root: &PathBuf| root.join(v).join(format!("seed{s}"));
            assert_eq!(
                log_without_wall_clock(&run(&slurm).join("train_log.csv")),
                log_without_wall_clock(&run(&local).join("train_log.csv")),
                "{v} seed {s}"
            );
            assert_eq!(
                std::fs::read_to_string(run(&slurm).join("eval_summary.json")).unwrap(),
                std::fs::read_to_string(run(&local).join("eval_summary.json")).unwrap()
            );
            // The task's log is next to its run.
            let log = std::fs::read_to_string(slurm.join(v).join(format!("seed{s}.log"))).unwrap();
            assert!(log.contains("== slurm task"), "{log}");
        }
    }

    // Again: everything is complete, nothing is submitted, the outputs are rewritten.
    let stdout = ok(&compare(&slurm, &["--executor", "slurm"]));
    assert!(
        stdout.contains("0 runs trained, 4 already complete"),
        "{stdout}"
    );
    assert_eq!(submissions(&slurm), 1);

    // A run that did not complete (here: its summary lost) is the only one resubmitted,
    // and it resumes from its checkpoint: its training log stays as it was.
    let run = slurm.join("goal_term/seed2");
    let log_before = std::fs::read_to_string(run.join("train_log.csv")).unwrap();
    std::fs::remove_file(run.join("run_summary.json")).unwrap();
    let stdout = ok(&compare(&slurm, &["--executor", "slurm"]));
    assert!(
        stdout.contains("submitted array job") && stdout.contains("(1 tasks)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("1 runs trained, 3 already complete"),
        "{stdout}"
    );
    assert_eq!(submissions(&slurm), 2);
    assert_eq!(
        std::fs::read_to_string(run.join("train_log.csv")).unwrap(),
        log_before
    );
    let log = std::fs::read_to_string(slurm.join("goal_term/seed2.log")).unwrap();
    assert!(log.contains("from its checkpoint"), "{log}");
}

#[test]
fn a_requeued_task_resumes_from_its_checkpoint_and_finishes() {
    if !cluster("a_requeued_task_resumes_from_its_checkpoint_and_finishes") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    let steps = (common::SHORT_BATCH * 200).to_string();
    let args = |extra: &[&str]| {
        let mut a = vec![
            "-q",
            "run",
            "static_circle",
            "--seeds",
            "1",
            "--executor",
            "slurm",
            "--out",
            out.to_str().unwrap(),
            "--steps",
            &steps,
            "--set",
            "ppo.checkpoint_every=5",
            "--set",
            "evaluation.protocol.spacing_m=1000",
        ]
        .into_iter()
        .map(str::to_string)
        .collect::<Vec<_>>();
        a.extend(common::short_set_args().iter().map(|s| s.to_string()));
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let run = |extra: &[&str]| {
        let a = args(extra);
        workbench(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let stdout = ok(&run(&["--no-wait"]));
    assert!(stdout.contains("submitted array job"), "{stdout}");
    let subs = std::fs::read_to_string(out.join("slurm/submissions.json")).unwrap();
    let array =
        serde_json::from_str::<serde_json::Value>(&subs).unwrap()["submissions"][0]["array_id"]
            .as_str()
            .unwrap()
            .to_string();

    // Wait for a checkpoint mid-training, then requeue the task.
    let ckpt = out.join("seed1/checkpoint.ckpt");
    let t0 = Instant::now();
    while !ckpt.is_file() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no checkpoint after 120 s\n{}",
            daemon_logs()
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let task = format!("{array}_0");
    let o = Command::new("scontrol")
        .args(["requeue", &task])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Slurm holds a requeued job for about two minutes; release it once it waits.
    let t0 = Instant::now();
    let mut held = Held::default();
    while !held.release_waiting() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the requeued task never waited in the queue\n{}",
            daemon_logs()
        );
        std::thread::sleep(Duration::from_millis(500));
    }

    // The same command again: the task is in the queue, so nothing is submitted; it
    // follows the array to its end.
    let stdout = ok(&run(&[]));
    assert!(stdout.contains("1 runs already in the queue"), "{stdout}");
    assert!(
        stdout.contains("1 runs trained, 0 already complete"),
        "{stdout}"
    );
    assert_eq!(submissions(&out), 1);

    let log = std::fs::read_to_string(out.join("seed1.log")).unwrap();
    assert!(
        log.contains("start 1,") && log.contains("start 2,"),
        "{log}"
    );
    assert!(
        log.contains("continuing") && log.contains("from its checkpoint"),
        "{log}"
    );
    common::assert_complete_run(&out.join("seed1"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("seed1/run_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["steps"].as_u64().unwrap().to_string(), steps);
    // The log covers every iteration once, across both starts.
    let rows = log_without_wall_clock(&out.join("seed1/train_log.csv"));
    assert_eq!(rows.len() - 1, 200);
}

#[test]
fn a_task_near_its_time_limit_checkpoints_requeues_itself_and_finishes() {
    if !cluster("a_task_near_its_time_limit_checkpoints_requeues_itself_and_finishes") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    // About 35 s of training on a 2-vCPU AMD EPYC (8,000 iterations took 17 s once
    // evaluation ran on both cores; 8,000 then finished before the warning): longer than
    // the 15 s before the warning, so the first start is signalled and requeued; a slower
    // machine requeues more often, which the test allows.
    let iterations = 16_000;
    let steps = (common::SHORT_BATCH * iterations).to_string();
    // The training, the same on the cluster and in the local run it is compared with below.
    let mut training: Vec<String> = [
        "--steps",
        &steps,
        "--set",
        "ppo.threads=1",
        "--set",
        "evaluation.protocol.spacing_m=1000",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    training.extend(common::short_set_args().iter().map(|s| s.to_string()));
    let mut args: Vec<String> = [
        "-q",
        "run",
        "static_circle",
        "--seeds",
        "1",
        "--executor",
        "slurm",
        "--time",
        "1",
        "--checkpoint-warning",
        "45",
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(training.iter().cloned());
    let mut child = Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(&args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("WORKBENCH_SLURM_POLL_S", "0.5")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Slurm holds a requeued job for about two minutes; release it whenever it waits.
    let t0 = Instant::now();
    let mut held = Held::default();
    while child.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "not finished after 600 s\n{}",
            daemon_logs()
        );
        held.release_waiting();
        std::thread::sleep(Duration::from_millis(500));
    }
    ok(&child.wait_with_output().unwrap());
    let log = std::fs::read_to_string(out.join("seed1.log")).unwrap();
    assert!(
        log.contains("time limit near, checkpointed; requeueing"),
        "{log}"
    );
    assert!(log.contains("start 2,"), "{log}");
    assert!(log.contains("from its checkpoint"), "{log}");
    common::assert_complete_run(&out.join("seed1"));
    let rows = log_without_wall_clock(&out.join("seed1/train_log.csv"));
    assert_eq!(rows.len() as u64 - 1, iterations);
    // The study's table is written.
    assert!(out.join("comparison.md").is_file());
    // Requeued and resumed, the run is bit for bit the same command run once, locally.
    let local = dir.path().join("local");
    ok(&Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(["-q", "run", "static_circle", "--seed", "1", "--out"])
        .arg(&local)
        .args(&training)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap());
    assert_eq!(rows, log_without_wall_clock(&local.join("train_log.csv")));
}

/// Runs without a cluster: bad executor options stop the command with exit code 2
/// before anything is trained or submitted.
#[test]
fn executor_options_are_checked_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let cases: &[(&[&str], &str)] = &[
        (&["--executor", "slurm", "--time", "1:2:3:4"], "--time"),
        (
            &[
                "--executor",
                "slurm",
                "--time",
                "1",
                "--checkpoint-warning",
                "90",
            ],
            "--checkpoint-warning",
        ),
        (&["--executor", "slurm", "--mem", "4GB"], "--mem"),
        (
            &["--executor", "slurm", "--cpus-per-task", "0"],
            "--cpus-per-task",
        ),
        (
            &["--executor", "slurm", "--sbatch-arg=--array=0-9"],
            "sets this option itself",
        ),
        (&["--partition", "cpu"], "applies to --executor slurm only"),
        (&["--executor", "cluster"], "invalid value 'cluster'"),
    ];
    for (extra, needle) in cases {
        let o = compare(&out, extra);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{extra:?}: {}",
            common::stderr(&o)
        );
        assert!(
            common::stderr(&o).contains(needle),
            "{extra:?}: {}",
            common::stderr(&o)
        );
        assert!(!out.join("paper").exists(), "{extra:?} trained something");
    }
    // A single run takes no executor.
    let o = workbench(&["run", "static_circle", "--executor", "slurm"]);
    assert_eq!(o.status.code(), Some(2), "{}", common::stderr(&o));
    assert!(
        common::stderr(&o).contains("--seeds"),
        "{}",
        common::stderr(&o)
    );
    let o = workbench(&["run", "static_circle", "--seeds", "3-1"]);
    assert_eq!(o.status.code(), Some(2), "{}", common::stderr(&o));
    assert!(
        common::stderr(&o).contains("backwards"),
        "{}",
        common::stderr(&o)
    );
}
