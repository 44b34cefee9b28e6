//! The corpus of bad inputs, through the built binary: each is refused before any work
//! starts, with the expected exit code (2: bad input, 1: a failure while working) and a
//! message naming what to fix — never a panic, an abort or a silent acceptance.

mod common;

use std::path::{Path, PathBuf};

use common::{stderr, workbench};

/// `--set` overrides of an experiment, checked through `eval --policy straight` (which
/// fails at validation, before flying anything).
const OVERRIDES: &[(&str, &str, &[&str])] = &[
    // Beyond f32, the simulation's precision: too large, or so small it becomes 0.
    ("static_circle", "map.x_m=[0.0, 1e300]", &["map.x_m", "f32"]),
    (
        "static_circle",
        "evaluation.protocol.spacing_m=1e-300",
        &["spacing_m", "f32"],
    ),
    (
        "static_circle",
        "dynamics.dt_s=1e300",
        &["dynamics.dt_s", "f32"],
    ),
    (
        "static_circle",
        "dynamics.dt_s=1e-300",
        &["dynamics.dt_s", "f32"],
    ),
    (
        "static_circle",
        "dynamics.initial_speed_mps=1e300",
        &["initial_speed_mps", "f32"],
    ),
    (
        "static_circle",
        "reward.scale=1e-300",
        &["reward.scale", "f32"],
    ),
    (
        "static_circle",
        "reward.scale=1e300",
        &["reward.scale", "f32"],
    ),
    (
        "static_circle",
        "reward.length_unit_m=1e300",
        &["reward.length_unit_m", "f32"],
    ),
    (
        "static_circle",
        "reward.length_unit_m=1e-300",
        &["reward.length_unit_m", "f32"],
    ),
    (
        "static_circle",
        "observation.velocity_scale_mps=1e-300",
        &["velocity_scale_mps", "f32"],
    ),
    (
        "static_circle",
        "observation.goal_distance_scale_m=1e300",
        &["goal_distance_scale_m", "f32"],
    ),
    (
        "static_circle",
        "observation.obstacle_position_scale_m=1e-300",
        &["obstacle_position_scale_m", "f32"],
    ),
    (
        "moving_stochastic",
        "observation.intruder_distance_scale_m=1e300",
        &["intruder_distance_scale_m", "f32"],
    ),
    (
        "static_circle",
        "ppo.adam_eps=1e-300",
        &["ppo.adam_eps", "f32"],
    ),
    (
        "static_circle",
        "ppo.obs_clip=1e300",
        &["ppo.obs_clip", "f32"],
    ),
    (
        "static_circle",
        "ppo.learning_rate=1e-300",
        &["ppo.learning_rate", "f32"],
    ),
    (
        "static_circle",
        "safety.separation_m=1e300",
        &["safety.separation_m", "f32"],
    ),
    (
        "static_circle",
        "goal.radius_m=1e300",
        &["goal.radius_m", "f32"],
    ),
    (
        "static_circle",
        "goal.radius_m=1e-300",
        &["goal.radius_m", "f32"],
    ),
    (
        "static_circle_noisy_position",
        "uncertainty.radius_m=1e300",
        &["uncertainty.radius_m", "f32"],
    ),
    // Representable but beyond the documented limits.
    (
        "static_circle",
        "map.x_m=[0.0, 1e9]",
        &["map.x_m", "exceeds the limit"],
    ),
    (
        "static_circle",
        "reward.c_g=1e9",
        &["reward.c_g", "exceeds the limit"],
    ),
    (
        "static_circle",
        "reward.scale=1e30",
        &["reward.scale", "must be within"],
    ),
    (
        "static_circle",
        "dynamics.dt_s=1e6",
        &["dynamics.dt_s", "must be within"],
    ),
    (
        "moving_stochastic",
        "intruders.0.speed_mps=1e6",
        &["intruders[0].speed_mps", "must be within"],
    ),
    // Sizes that would not fit in memory.
    (
        "static_circle",
        "evaluation.protocol.spacing_m=0.001",
        &["evaluation.protocol", "at most 100000"],
    ),
    (
        "moving_stochastic",
        "evaluation.protocol.episodes=4294967295",
        &["evaluation.protocol", "at most 100000"],
    ),
    (
        "static_circle",
        "ppo.hidden_units=100000000",
        &["ppo.hidden_units", "1..=4096"],
    ),
    (
        "static_circle",
        "ppo.num_envs=100000000",
        &["ppo.num_envs", "1..=4096"],
    ),
    (
        "static_circle",
        "ppo.num_steps=100000000",
        &["ppo.num_steps"],
    ),
    (
        "static_circle",
        "episode.max_steps=4294967295",
        &["episode.max_steps", "1..=100000"],
    ),
    (
        "moving_stochastic",
        "episode.max_steps=100000",
        &["episode.max_steps", "recorded positions"],
    ),
    (
        "static_circle",
        "ppo.num_steps=1048576",
        &["ppo.num_envs", "floats"],
    ),
    (
        "static_circle",
        "ppo.update_epochs=1000000",
        &["ppo.update_epochs"],
    ),
    (
        "static_circle",
        "ppo.total_timesteps=18446744073709551615",
        &["ppo.total_timesteps"],
    ),
    // Not finite, negative, reversed, out of range.
    (
        "static_circle",
        "reward.c_g=nan",
        &["reward.c_g", "not a finite number"],
    ),
    (
        "static_circle",
        "reward.c_0=inf",
        &["reward.c_0", "not a finite number"],
    ),
    (
        "static_circle",
        "dynamics.dt_s=0",
        &["dynamics.dt_s", "must be within"],
    ),
    (
        "static_circle",
        "dynamics.max_turn_deg=270",
        &["dynamics.max_turn_deg"],
    ),
    (
        "static_circle",
        "safety.separation_m=-1",
        &["safety.separation_m", "must be >= 0"],
    ),
    (
        "static_circle",
        "map.y_m=[4000.0, 0.0]",
        &["map.y_m", "empty range"],
    ),
    (
        "static_circle",
        "uncertainty.kind=\"fog\"",
        &["unknown variant `fog`"],
    ),
    // Algorithms: an unknown kind, an unknown field of an algorithm's table, a value out of
    // its limits, a cost limit above what an episode can cost, a buffer smaller than a batch.
    (
        "static_circle",
        "algorithm.kind=\"td3\"",
        &["algorithm.kind", "td3"],
    ),
    (
        "static_circle",
        "algorithm.sac.batchsize=64",
        &["batchsize"],
    ),
    (
        "static_circle",
        "algorithm.ppo_lagrangian.cost_limt=0.1",
        &["cost_limt"],
    ),
    (
        "static_circle",
        "algorithm.sac.tau=2",
        &["algorithm.sac.tau"],
    ),
    (
        "static_circle",
        "algorithm.sac.buffer_size=100",
        &["algorithm.sac.batch_size", "buffer_size"],
    ),
    (
        "static_circle",
        "algorithm.ppo_lagrangian.cost_limit=1.5",
        &[
            "algorithm.ppo_lagrangian.cost_limit",
            "a conflict ends the episode",
        ],
    ),
    (
        "moving_stochastic",
        "algorithm.ppo_lagrangian.cost_limit=451",
        &["algorithm.ppo_lagrangian.cost_limit", "step cap"],
    ),
    (
        "static_circle",
        "algorithm.ppo_lagrangian.lambda_lr=0",
        &["algorithm.ppo_lagrangian.lambda_lr"],
    ),
    (
        "static_circle",
        "algorithm.ppo_lagrangian.num_envs=0",
        &["algorithm.ppo_lagrangian.num_envs"],
    ),
    ("static_circle", "ppo.gamma=1.5", &["ppo.gamma", "[0, 1]"]),
    ("static_circle", "ppo.gamma=nan", &["ppo.gamma", "[0, 1]"]),
    ("static_circle", "ppo.clip_coef=0", &["ppo.clip_coef"]),
    (
        "static_circle",
        "ppo.log_std_init=1e300",
        &["ppo.log_std_init"],
    ),
    ("static_circle", "ppo.threads=0", &["ppo.threads"]),
    (
        "static_circle",
        "ppo.checkpoint_every_s=0",
        &["ppo.checkpoint_every_s"],
    ),
    (
        "static_circle",
        "ppo.eval_episodes=0",
        &["ppo.eval_episodes"],
    ),
    (
        "static_circle_noisy_position",
        "uncertainty.probability=1.5",
        &["uncertainty.probability"],
    ),
    (
        "static_circle",
        "episode.max_steps=-1",
        &["episode.max_steps"],
    ),
    // Batches that do not split as asked.
    (
        "static_circle",
        "ppo.num_minibatches=3",
        &["ppo.num_minibatches", "does not divide"],
    ),
    (
        "static_circle",
        "ppo.num_minibatches=8192",
        &["ppo.num_minibatches", "minibatches of 1"],
    ),
    (
        "static_circle",
        "ppo.num_minibatches=0",
        &["ppo.num_minibatches"],
    ),
    // Geometry that cannot work.
    (
        "static_circle",
        "obstacles.0.center_m=[100.0, 100.0]",
        &["obstacles[0]", "outside the map"],
    ),
    (
        "static_circle",
        "goal.position_m=[5000.0, 100.0]",
        &["goal.position_m", "outside the map"],
    ),
    (
        "moving_deterministic",
        "safety.separation_m=500",
        &["intruders[0]", "begin in conflict"],
    ),
    (
        "moving_deterministic",
        "start.y_m=[1700.0, 1700.0]",
        &["intruders[0]", "begin in conflict"],
    ),
    (
        "moving_stochastic",
        "spawn.min_intruder_distance_m=5000",
        &["spawn.min_intruder_distance_m"],
    ),
    (
        "static_circle",
        "reward.c_1=17",
        &["reward.c_1", "intruders"],
    ),
    // Arrays of the wrong length, malformed or unknown keys and values.
    ("static_circle", "map.x_m=[0.0]", &["map.x_m", "exactly 2"]),
    (
        "static_circle",
        "map.x_m=[0.0, 1.0, 2.0]",
        &["map.x_m", "exactly 2"],
    ),
    (
        "static_circle",
        "goal.position_m=[1.0, 2.0, 3.0]",
        &["goal.position_m", "exactly 2"],
    ),
    (
        "static_circle",
        "reward.c_gg=0.01",
        &["unknown field `c_gg`"],
    ),
    (
        "static_circle",
        "rewards.c_g=0.01",
        &["unknown field `rewards`"],
    ),
    (
        "static_circle",
        "reward.c_g=abc",
        &["reward.c_g", "invalid type"],
    ),
    ("static_circle", "reward.c_g", &["expected KEY=VALUE"]),
    (
        "static_circle",
        "obstacles.9.radius_m=1",
        &["index 9 out of range"],
    ),
    ("static_circle", "ppo.num_envs=2.5", &["ppo.num_envs"]),
    ("static_circle", "ppo.num_envs=-1", &["ppo.num_envs"]),
];

/// Text edits of a paper-case file, loaded as a file.
const FILES: &[(&str, &str, &str, &[&str])] = &[
    (
        "static_circle",
        "x_m = [0.0, 4000.0]",
        "x_m = [0.0, 4000.0, 5.0]",
        &["line", "exactly 2"],
    ),
    (
        "static_circle",
        "position_m = [2500.0, 2500.0]",
        "position_m = [2500.0]",
        &["exactly 2"],
    ),
    ("static_circle", "[goal]", "[goal", &["line"]),
    (
        "static_circle",
        "center_m = [1160.0, 1560.0]\nradius_m = 250.0",
        "center_m = [2500.0, 2500.0]\nradius_m = 450.0",
        &["goal", "separation zone"],
    ),
    (
        "static_circle",
        "radius_m = 400.0",
        "radius_m = 400.0\nradius_ft = 1312.0",
        &["radius_ft"],
    ),
    (
        "static_circle",
        "dt_s = 1.0",
        "dt_s = 1e-300",
        &["dynamics.dt_s", "f32"],
    ),
    (
        "static_circle",
        "dt_s = 1.0",
        "dt_s = \"one\"",
        &["dt_s", "invalid type"],
    ),
    (
        "moving_stochastic",
        "episodes = 500",
        "episodes = 4294967296",
        &["episodes"],
    ),
    (
        "static_circle",
        "name = \"static_circle\"",
        "name = \"\"",
        &["name", "empty"],
    ),
];

fn expect(args: &[&str], code: i32, needles: &[&str]) -> Result<(), String> {
    let o = workbench(args);
    let err = stderr(&o);
    if o.status.code() != Some(code) {
        return Err(format!(
            "{args:?}: exit {:?}, want {code}: {err}",
            o.status.code()
        ));
    }
    if err.contains("panicked") || err.contains("memory allocation") {
        return Err(format!("{args:?} crashed: {err}"));
    }
    for n in needles {
        if !err.contains(n) {
            return Err(format!("{args:?}: `{n}` missing from: {err}"));
        }
    }
    Ok(())
}

fn paper_file(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("experiments/{name}.toml")),
    )
    .unwrap()
}

#[test]
fn every_bad_override_and_file_is_refused_with_a_message_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    let mut failures = Vec::new();
    for (exp, set, needles) in OVERRIDES {
        let args = [
            "eval", exp, "--policy", "straight", "--out", o, "--set", set,
        ];
        failures.extend(expect(&args, 2, needles).err());
    }
    for (k, (exp, from, to, needles)) in FILES.iter().enumerate() {
        let text = paper_file(exp);
        assert!(text.contains(from), "{exp}.toml has `{from}`");
        let path = dir.path().join(format!("case{k}.toml"));
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
        let mut n = needles.to_vec();
        n.push(path.file_name().unwrap().to_str().unwrap());
        let args = [
            "eval",
            path.to_str().unwrap(),
            "--policy",
            "straight",
            "--out",
            o,
        ];
        failures.extend(expect(&args, 2, &n).err());
    }
    assert!(
        failures.is_empty(),
        "{} of {} inputs mishandled:\n{}",
        failures.len(),
        OVERRIDES.len() + FILES.len(),
        failures.join("\n")
    );
    assert!(
        !out.join("eval_summary.json").exists(),
        "nothing was evaluated"
    );
}

fn trained_run(dir: &Path) -> PathBuf {
    let run = dir.join("run");
    let mut args = vec!["-q", "run", "static_circle", "--steps", "1024", "--out"];
    args.push(run.to_str().unwrap());
    let set = common::short_set_args();
    args.extend(set.iter().copied());
    args.extend(["--set", "ppo.eval_every=0"]);
    let o = workbench(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    run
}

#[test]
fn bad_arguments_checkpoints_and_resumes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let run = trained_run(dir.path());
    let r = run.to_str().unwrap();
    let ckpt = run.join("checkpoint.ckpt");
    let before = std::fs::read(&ckpt).unwrap();
    let summary_before = std::fs::read(run.join("eval_summary.json")).unwrap();
    let garbage = dir.path().join("garbage.ckpt");
    std::fs::write(&garbage, b"not a checkpoint").unwrap();
    let mut flipped = before.clone();
    let at = flipped.len() / 2;
    flipped[at] ^= 0x80;
    let flipped_path = dir.path().join("flipped.ckpt");
    std::fs::write(&flipped_path, &flipped).unwrap();
    let busy_file = dir.path().join("a-file");
    std::fs::write(&busy_file, "x").unwrap();
    let under_file = busy_file.join("out");
    let g = garbage.to_str().unwrap();
    let f = flipped_path.to_str().unwrap();
    let u = under_file.to_str().unwrap();
    let cases: &[(&[&str], i32, &[&str])] = &[
        (
            &["eval", "static_circel", "--policy", "straight"],
            2,
            &["unknown experiment", "static_circle"],
        ),
        (
            &["eval", "static_circle", "--policy", "ppo-magic"],
            2,
            &["unknown policy"],
        ),
        (&["eval", "static_circle", "--policy", g], 2, &["bad magic"]),
        (
            &["eval", "static_circle", "--policy", f],
            2,
            &["checksum mismatch"],
        ),
        (
            &["eval", "moving_stochastic", "--policy", r],
            2,
            &["trained on experiment `static_circle`"],
        ),
        (
            &["eval", "static_circle", "--policy", "straight", "--out", u],
            1,
            &["a-file/out"],
        ),
        (&["run", "static_circle", "--steps", "0"], 2, &["--steps"]),
        (
            &["run", "static_circle", "--out", r],
            2,
            &["not empty", "--resume"],
        ),
        (
            &["run", "static_circle", "--resume", r],
            2,
            &["completed run", "--steps"],
        ),
        (
            &["run", "static_circle", "--resume", r, "--steps", "512"],
            2,
            &["would not extend"],
        ),
        (
            &["run", "static_circle", "--resume", r, "--steps", "1024"],
            2,
            &["would not extend"],
        ),
        (
            &["run", "static_circle", "--resume", r, "--seed", "9"],
            2,
            &["--seed", "--resume"],
        ),
        (
            &[
                "run",
                "static_circle",
                "--resume",
                r,
                "--set",
                "reward.c_g=1",
            ],
            2,
            &["--set cannot change"],
        ),
        (
            &["run", "static_rect", "--resume", r],
            2,
            &["holds a run of `static_circle`"],
        ),
        (
            &["run", "static_circle", "--resume", g],
            2,
            &["not a run directory"],
        ),
        (
            &["results", "--update", g],
            2,
            &["lacks the results markers"],
        ),
        (
            &["eval", "static_circle", "--record", "160"],
            2,
            &["--record", "beyond the protocol's 160"],
        ),
        (
            &["eval", "static_circle", "--record", "3-x"],
            2,
            &["--record", "not an episode index"],
        ),
    ];
    let mut failures = Vec::new();
    for (args, code, needles) in cases {
        failures.extend(expect(args, *code, needles).err());
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The completed run was not touched by any of it.
    assert_eq!(std::fs::read(&ckpt).unwrap(), before);
    assert_eq!(
        std::fs::read(run.join("eval_summary.json")).unwrap(),
        summary_before
    );
}

#[test]
fn a_completed_run_is_extended_only_by_a_larger_steps_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let run = trained_run(dir.path());
    let o = workbench(&[
        "run",
        "static_circle",
        "--resume",
        run.to_str().unwrap(),
        "--steps",
        "2048",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("extending the completed run"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run_summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["steps"], 2048);
    assert_eq!(s["status"], "completed");
}

#[test]
fn negative_counts_and_seeds_are_read_as_values_and_refused_saying_what_they_must_be() {
    for args in [
        &["run", "static_circle", "--steps", "-5"][..],
        &["run", "static_circle", "--seed", "-1"],
        &["eval", "moving_stochastic", "--draws", "-3"],
        &[
            "compare",
            "moving_stochastic",
            "--variant",
            "a",
            "--seeds",
            "-2",
        ],
    ] {
        if let Err(e) = expect(args, 2, &["is not a whole number"]) {
            panic!("{e}");
        }
        let err = stderr(&workbench(args));
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
    }
}
