//! The CLI through the built binary: bad inputs give clear errors and exit code 2.

mod common;

use common::{short_set_args, stderr, workbench};

use std::path::Path;
use std::process::Command;

/// Asserts a failure with exit code 2 whose message contains every `needle`.
fn fails_with(args: &[&str], needles: &[&str]) {
    let o = workbench(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` missing from: {err}");
    }
}

#[test]
fn list_names_every_experiment() {
    let o = workbench(&["list"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    for name in [
        "static_circle",
        "static_rect",
        "static_circle_noisy_position",
        "static_circle_inflated",
        "moving_stochastic",
        "moving_deterministic",
    ] {
        assert!(out.lines().any(|l| l.starts_with(name)), "{name} in {out}");
    }
}

#[test]
fn unknown_experiment_lists_the_valid_names() {
    fails_with(
        &["eval", "static_circl", "--policy", "straight"],
        &[
            "unknown experiment `static_circl`",
            "static_circle",
            "moving_stochastic",
        ],
    );
}

#[test]
fn bad_overrides_name_the_field() {
    let out = tempfile::tempdir().unwrap();
    let o = out.path().to_str().unwrap();
    let base = ["eval", "static_circle", "--policy", "straight", "--out", o];
    let case = |set: &str, needles: &[&str]| {
        let mut args = base.to_vec();
        args.extend(["--set", set]);
        fails_with(&args, needles);
    };
    case("reward.c_gg=0.01", &["reward.c_gg", "unknown field `c_gg`"]);
    case("rewards.c_g=0.01", &["unknown field `rewards`"]);
    case("reward.c_g=abc", &["reward.c_g", "invalid type"]);
    case("reward.c_g", &["expected KEY=VALUE"]);
    case(
        "dynamics.initial_speed_mps=-5",
        &["dynamics.initial_speed_mps", "must be within [0, 10000]"],
    );
    case(
        "dynamics.speed_range_mps=[10.0, 5.0]",
        &["dynamics.speed_range_mps", "empty range"],
    );
    case(
        "obstacles.0.center_m=[100.0, 100.0]",
        &["obstacles[0]", "outside the map"],
    );
    case("obstacles.9.radius_m=1", &["index 9 out of range"]);
    case(
        "safety.separation_m=-1",
        &["safety.separation_m", "must be >= 0"],
    );
    case("goal.radius_m=0", &["goal.radius_m", "must be >= 0.001 m"]);
    case("reward.c_1=17", &["reward.c_1", "intruders"]);
    case("episode.max_steps=0", &["episode.max_steps"]);
    case("uncertainty.kind=\"fog\"", &["unknown variant `fog`"]);
    // Nothing was written for the failed commands.
    assert!(!out.path().join("eval_summary.json").exists());
}

#[test]
fn malformed_and_unknown_keys_in_files_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/static_circle.toml"),
    )
    .unwrap();
    let bad_syntax = dir.path().join("broken.toml");
    std::fs::write(&bad_syntax, text.replace("[goal]", "[goal")).unwrap();
    fails_with(
        &["eval", bad_syntax.to_str().unwrap(), "--policy", "straight"],
        &["broken.toml", "line"],
    );
    let unknown = dir.path().join("extra.toml");
    std::fs::write(
        &unknown,
        text.replace("radius_m = 400.0", "radius_m = 400.0\nradius_ft = 1312.0"),
    )
    .unwrap();
    fails_with(
        &["eval", unknown.to_str().unwrap(), "--policy", "straight"],
        &["extra.toml", "radius_ft"],
    );
    let missing = dir.path().join("nothere.toml");
    let o = workbench(&["eval", missing.to_str().unwrap(), "--policy", "straight"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("nothere.toml"));
}

#[test]
fn unknown_policy_and_unwritable_output_are_errors() {
    fails_with(
        &["eval", "static_circle", "--policy", "ppo-magic"],
        &[
            "unknown policy `ppo-magic`",
            "straight",
            "velocity_obstacle",
        ],
    );
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = file.join("sub");
    let o = workbench(&[
        "eval",
        "static_circle",
        "--policy",
        "straight",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("a-file/sub"), "{}", stderr(&o));
}

#[test]
fn eval_writes_a_summary_matching_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let o = workbench(&[
        "eval",
        "static_circle",
        "--policy",
        "straight",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "reward.c_g=0.002",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["episodes"], 160);
    let successes = summary["successes"].as_u64().unwrap();
    assert!(table.contains(&format!("{successes} / 160")), "{table}");
    assert_eq!(summary["per_episode"].as_array().unwrap().len(), 160);
}

#[test]
fn eval_draws_repeat_the_protocol_with_fresh_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("draws");
    let base = [
        "eval",
        "moving_stochastic",
        "--policy",
        "straight",
        "--set",
        "evaluation.protocol.episodes=60",
    ];
    let mut args = base.to_vec();
    args.extend(["--draws", "4", "--out", out.to_str().unwrap()]);
    let o = workbench(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let d = read(&out.join("eval_draws.json"));
    let summary = read(&out.join("eval_summary.json"));
    let draws = d["draws"].as_array().unwrap();
    assert_eq!(draws.len(), 4);
    assert_eq!(d["episodes"], 60);
    // Draw 1 is the test protocol itself; draw k has seed 100000 + (k-1)·2⁴⁰.
    assert_eq!(draws[0]["successes"], summary["successes"]);
    for (k, dr) in draws.iter().enumerate() {
        assert_eq!(dr["seed"].as_u64().unwrap(), 100_000 + ((k as u64) << 40));
    }
    let counts: Vec<f64> = draws
        .iter()
        .map(|x| x["successes"].as_f64().unwrap())
        .collect();
    assert!(
        counts.iter().any(|&c| c != counts[0]),
        "fresh scenarios: {counts:?}"
    );
    let mean = counts.iter().sum::<f64>() / 4.0;
    assert!((d["mean"].as_f64().unwrap() - mean).abs() < 1e-9);
    assert_eq!(
        d["min"].as_f64().unwrap(),
        counts.iter().cloned().fold(f64::MAX, f64::min)
    );
    // A draw is the protocol with that seed: the third, evaluated on its own.
    let third = dir.path().join("third");
    let seed = format!("evaluation.seed={}", draws[2]["seed"]);
    let mut args = base.to_vec();
    args.extend(["--set", &seed, "--out", third.to_str().unwrap()]);
    let o = workbench(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        read(&third.join("eval_summary.json"))["successes"],
        draws[2]["successes"]
    );
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        !table.contains("draws of"),
        "one draw prints no spread: {table}"
    );

    fails_with(
        &[
            "eval",
            "moving_stochastic",
            "--policy",
            "straight",
            "--draws",
            "0",
        ],
        &["--draws 0", "[1, 4096]"],
    );
    fails_with(
        &[
            "eval",
            "static_circle",
            "--policy",
            "straight",
            "--draws",
            "3",
        ],
        &["--draws 3", "`static_circle`", "no randomness"],
    );
}

fn run_args<'a>(exp: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["-q", "run", exp, "--out", out];
    v.extend(short_set_args());
    v.extend_from_slice(extra);
    v
}

#[test]
fn run_writes_a_complete_run_directory_and_eval_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = workbench(&run_args(
        "static_circle",
        out.to_str().unwrap(),
        &[
            "--steps",
            "2048",
            "--seed",
            "3",
            "--set",
            "ppo.eval_every=1024",
            "--set",
            "ppo.eval_episodes=8",
            "--set",
            "run.keep_policy_every=1024",
            "--test-curve",
        ],
    ));
    assert!(o.status.success(), "{}", stderr(&o));
    common::assert_complete_run(&out);
    // Validation every 1024 steps: two rows, each with the test protocol's count beside it;
    // the best validation policy is kept and scored on the test protocol.
    let run = workbench::app::run_dir::RunDir::at(&out);
    let evals = run.read_eval_log().unwrap();
    assert_eq!(
        evals.iter().map(|e| e.step).collect::<Vec<_>>(),
        [1024, 2048]
    );
    assert!(
        evals
            .iter()
            .all(|e| e.episodes == 8 && e.test_episodes == Some(160))
    );
    let best = workbench::app::eval_log::best(&evals).unwrap();
    let done = run.read_summary().unwrap();
    assert_eq!(done.best_step, Some(best.step));
    assert!(run.best_checkpoint().is_file());
    let best_eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.eval_best()).unwrap()).unwrap();
    assert_eq!(best_eval["episodes"], 160);
    assert_eq!(
        done.best_eval_successes,
        best_eval["successes"].as_u64().map(|k| k as usize)
    );
    assert!(done.eval_time_s.unwrap() > 0.0);
    let log = std::fs::read_to_string(out.join("train_log.csv")).unwrap();
    let rows = workbench::agents::log::from_csv(&log).unwrap();
    assert_eq!(rows.len(), 4, "2048 steps / 512 per iteration");
    assert_eq!(rows.last().unwrap().step, 2048);
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("total_timesteps = 2048") && config.contains("num_envs = 4"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["steps"], 2048);
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval_summary.json")).unwrap())
            .unwrap();
    assert_eq!(eval["episodes"], 160);

    // The same policy evaluated from the run directory gives the same successes.
    let eval_out = dir.path().join("eval");
    let o = workbench(&[
        "-q",
        "eval",
        "static_circle",
        "--policy",
        out.to_str().unwrap(),
        "--out",
        eval_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(eval_out.join("eval_summary.json")).unwrap())
            .unwrap();
    assert_eq!(again["successes"], eval["successes"]);
    assert_eq!(again["per_episode"], eval["per_episode"]);

    // `run.keep_policy_every = 1024` kept the policies of steps 1024 and 2048, named so
    // that they sort by step; the last is the final policy, the first another one.
    let mut kept: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("policy_"))
        .collect();
    kept.sort();
    assert_eq!(
        kept,
        ["policy_000000001024.ckpt", "policy_000000002048.ckpt"]
    );
    assert_eq!(run.kept_policy(2048), out.join(&kept[1]));
    // The layout knows each kept name, a step of 13 digits too, and nothing like it.
    use workbench::app::run_dir::RunDir;
    let name = |step: u64| {
        let p = run.kept_policy(step);
        p.file_name().unwrap().to_string_lossy().into_owned()
    };
    assert!(RunDir::is_kept_policy(&name(2048)));
    assert!(RunDir::is_kept_policy(&name(1_000_000_000_512)));
    for other in [
        "policy_2048.ckpt",
        "policy_00000000204x.ckpt",
        "policy_000000002048.json",
    ] {
        assert!(!RunDir::is_kept_policy(other), "{other}");
    }
    let kept_eval = |step: u64| -> serde_json::Value {
        let o_dir = dir.path().join(format!("eval-{step}"));
        let o = workbench(&[
            "-q",
            "eval",
            "static_circle",
            "--policy",
            run.kept_policy(step).to_str().unwrap(),
            "--out",
            o_dir.to_str().unwrap(),
            "--record",
            "0",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str(&std::fs::read_to_string(o_dir.join("eval_summary.json")).unwrap())
            .unwrap()
    };
    assert_eq!(kept_eval(2048)["per_episode"], eval["per_episode"]);
    assert_ne!(
        std::fs::read(run.kept_policy(1024)).unwrap(),
        std::fs::read(run.kept_policy(2048)).unwrap()
    );
    assert_eq!(kept_eval(1024)["episodes"], 160);

    // A run directory is never overwritten.
    fails_with(
        &run_args("static_circle", out.to_str().unwrap(), &["--steps", "512"]),
        &["already exists", "--resume"],
    );
    // A checkpoint of another experiment with the same observation and action layout
    // evaluates, saying so; one of another layout is refused.
    let other = dir.path().join("on-rect");
    let o = workbench(&[
        "eval",
        "static_rect",
        "--policy",
        out.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
        "--record",
        "0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("trained on `static_circle`, evaluated on `static_rect`"),
        "{}",
        stderr(&o)
    );
    fails_with(
        &[
            "eval",
            "moving_stochastic",
            "--policy",
            out.to_str().unwrap(),
        ],
        &["trained on experiment `static_circle`", "layout differs"],
    );
    // A corrupt checkpoint is refused.
    std::fs::write(out.join("checkpoint.ckpt"), b"garbage").unwrap();
    fails_with(
        &["eval", "static_circle", "--policy", out.to_str().unwrap()],
        &["checkpoint", "bad magic"],
    );
}

/// Starts the binary in the repository root with standard error piped.
fn spawn_workbench(args: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Sends `sig` (e.g. `-INT`) to `child`.
fn signal(child: &std::process::Child, sig: &str) {
    let kill = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
}

#[test]
fn ctrl_c_checkpoints_and_resume_continues_the_step_count() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let args = run_args(
        "moving_stochastic",
        out.to_str().unwrap(),
        &["--steps", "50000000", "--set", "ppo.checkpoint_every=1000"],
    );
    let mut child = spawn_workbench(&args);
    // Wait for the log's first write (the first validation point), then press Ctrl-C.
    let log = out.join("train_log.csv");
    let t0 = std::time::Instant::now();
    while !log.exists() {
        assert!(t0.elapsed().as_secs() < 60, "no iteration logged");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    signal(&child, "-INT");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["status"], "interrupted");
    let steps = summary["steps"].as_u64().unwrap();
    assert!(
        steps > 0 && steps.is_multiple_of(512) && steps < 50_000_000,
        "{steps}"
    );
    assert!(out.join("checkpoint.ckpt").is_file());
    // The recording was closed properly: it decodes to the end and holds the logged rows.
    let file = std::io::BufReader::new(std::fs::File::open(out.join("run.rrd")).unwrap());
    let mut train_rows = 0;
    for msg in rerun::external::re_log_encoding::DecoderApp::decode_eager(file).unwrap() {
        if let rerun::log::LogMsg::ArrowMsg(_, arrow) = msg.unwrap() {
            let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).unwrap();
            if chunk.entity_path().to_string() == "/train/entropy" && !chunk.is_static() {
                train_rows += chunk.num_rows();
            }
        }
    }
    assert_eq!(
        train_rows as u64,
        steps / 512,
        "one entropy row per iteration"
    );

    // Resume with a smaller total: it continues from `steps` and stops one iteration later.
    let total = (steps + 512).to_string();
    let o = workbench(&[
        "-q",
        "run",
        "moving_stochastic",
        "--resume",
        out.to_str().unwrap(),
        "--steps",
        &total,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = workbench::agents::log::from_csv(&std::fs::read_to_string(&log).unwrap()).unwrap();
    assert_eq!(rows.last().unwrap().step, steps + 512);
    assert_eq!(rows.len() as u64, steps / 512 + 1, "log rows continue");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["status"], "completed");
    // Resuming under another experiment's name or with --set is refused.
    fails_with(
        &["run", "static_circle", "--resume", out.to_str().unwrap()],
        &["holds a run of `moving_stochastic`"],
    );
    fails_with(
        &[
            "run",
            "moving_stochastic",
            "--resume",
            out.to_str().unwrap(),
            "--set",
            "reward.c_g=1",
        ],
        &["--set cannot change a resumed run"],
    );
}

#[test]
fn a_non_finite_loss_stops_training_with_an_error_naming_the_iteration() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // A learning rate of 1e30 (valid, absurd) throws the parameters to infinity.
    let o = workbench(&run_args(
        "static_circle",
        out.to_str().unwrap(),
        &["--steps", "8192", "--set", "ppo.learning_rate=1e30"],
    ));
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("non-finite loss at iteration")
            && err.contains("ppo.learning_rate")
            && !err.contains("panicked"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["status"], "failed");
    assert!(!out.join("eval_summary.json").exists());
}

#[test]
fn sigterm_stops_a_training_like_ctrl_c_and_piped_output_shows_progress_lines() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // Not quiet: progress is wanted, and standard error is a pipe.
    let mut args = vec!["run", "moving_stochastic", "--out", out.to_str().unwrap()];
    args.extend(short_set_args());
    // A budget far beyond the first progress line (the training is stopped there): 1 M
    // short steps finished inside 10 s once the update got faster.
    args.extend(["--steps", "50000000", "--set", "ppo.checkpoint_every=1000"]);
    let mut child = spawn_workbench(&args);
    // Standard error is a pipe, not a terminal: a plain progress line every 10 s.
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            let _ = tx.send(line);
        }
    });
    let line = loop {
        let l = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .expect("a progress line within a minute");
        if l.starts_with("step ") {
            break l;
        }
    };
    assert!(
        line.contains("/50000000") && line.contains("success") && line.contains("steps/s"),
        "{line}"
    );
    signal(&child, "-TERM");
    let status = child.wait().unwrap();
    assert_eq!(
        status.code(),
        Some(130),
        "graceful stop, not death by signal"
    );
    let run = workbench::app::run_dir::RunDir::at(&out);
    let summary = run.read_summary().unwrap();
    assert_eq!(summary.status, workbench::app::run_dir::Status::Interrupted);
    assert!(summary.steps > 0 && summary.steps < 50_000_000);
    // The checkpoint holds every logged iteration: nothing trained is lost.
    let rows = run.read_log().unwrap();
    assert_eq!(rows.last().unwrap().step, summary.steps);
    assert!(run.has_checkpoint());
}

/// `WORKBENCH_MAX_STEPS` caps a run's budget, says so, and the run directory records the
/// capped budget; a malformed value is refused before any work.
#[test]
fn the_budget_variable_caps_a_run_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut args = vec![
        "-q",
        "run",
        "static_circle",
        "--steps",
        "100000",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "evaluation.protocol.spacing_m=1000",
    ];
    args.extend(short_set_args());
    let o = Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(&args)
        .env("WORKBENCH_MAX_STEPS", "1024")
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(
            "WORKBENCH_MAX_STEPS=1024 caps run.total_timesteps at 1024 (the experiment asks 100000)"
        ),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["steps"], 1024, "two iterations of 512");
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("total_timesteps = 1024"), "{config}");
    for bad in ["0", "ten", "-5", "1.5"] {
        let o = Command::new(env!("CARGO_BIN_EXE_workbench"))
            .args(["run", "static_circle", "--out"])
            .arg(dir.path().join(format!("bad{bad}")))
            .env("WORKBENCH_MAX_STEPS", bad)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("WORKBENCH_MAX_STEPS"), "{bad}: {err}");
        assert!(
            !dir.path().join(format!("bad{bad}")).exists(),
            "{bad}: nothing written"
        );
    }
}
