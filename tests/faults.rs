//! Faults during training, through the built binary: SIGKILL then resume, two writers on
//! one folder, a full disk (a tiny tmpfs, where the test may mount one).

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

use common::{short_set_args, stderr, workbench};
use workbench::app::run_dir::{RunDir, Status};

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn run_args<'a>(out: &'a str, steps: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "-q",
        "run",
        "moving_stochastic",
        "--out",
        out,
        "--steps",
        steps,
    ];
    a.extend(short_set_args());
    // A short test protocol: the final evaluation is not what these tests are about.
    a.extend(["--set", "evaluation.protocol.episodes=20"]);
    a.extend(extra);
    a
}

fn wait_for(path: &Path, limit: Duration) {
    let t = Instant::now();
    while !path.exists() {
        assert!(t.elapsed() < limit, "{} never appeared", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn temp_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| workbench::app::output::is_temp_file(n))
        .collect()
}

#[test]
fn sigkill_loses_at_most_the_time_checkpoint_interval_and_resume_completes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = out.to_str().unwrap();
    // Iteration checkpoints off in effect (every 100,000 iterations): only the clock saves.
    let mut child = spawn(&run_args(
        o,
        // Longer than the 3.5 s before the kill on any machine in sight (400,000 short
        // steps took about 3 s here once the update got faster).
        "2000000",
        &[
            "--set",
            "ppo.checkpoint_every=100000",
            "--set",
            "ppo.checkpoint_every_s=1",
        ],
    ));
    let ckpt = out.join("checkpoint.ckpt");
    wait_for(&ckpt, Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(2500));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let killed_at = SystemTime::now();
    let age = killed_at
        .duration_since(std::fs::metadata(&ckpt).unwrap().modified().unwrap())
        .unwrap();
    assert!(
        age < Duration::from_secs(3),
        "the last checkpoint was {age:?} old at the kill (checkpoint_every_s = 1)"
    );
    // Nothing under a real name is half-written: the checkpoint loads, the log parses, the
    // recording exists only as a temp file.
    let run = RunDir::at(&out);
    run.read_log().unwrap();
    assert!(!run.run_recording().exists(), "no truncated run.rrd");
    let o2 = workbench(&["-q", "run", "moving_stochastic", "--resume", o]);
    assert!(o2.status.success(), "{}", stderr(&o2));
    let s = run.read_summary().unwrap();
    assert_eq!(s.status, Status::Completed);
    assert!(s.steps >= 2_000_000);
    assert!(run.run_recording().is_file());
    assert_eq!(
        temp_files(&out),
        Vec::<String>::new(),
        "stale temp files removed"
    );
}

#[test]
fn a_second_writer_on_a_folder_in_use_gets_an_error_naming_the_holder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = out.to_str().unwrap();
    let mut holder = spawn(&run_args(o, "2000000", &[]));
    wait_for(&out.join("config.toml"), Duration::from_secs(60));
    let pid = format!("pid {}", holder.id());
    let cases: [(&[&str], &[&str]); 3] = [
        (
            &["run", "moving_stochastic", "--resume", o],
            &["in use by another workbench process", &pid],
        ),
        (
            &[
                "eval",
                "moving_stochastic",
                "--policy",
                "straight",
                "--out",
                o,
            ],
            &["in use by another workbench process", &pid],
        ),
        (&["run", "moving_stochastic", "--out", o], &["not empty"]),
    ];
    for (args, needles) in cases {
        let r = workbench(args);
        let err = stderr(&r);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` missing from {err}");
        }
    }
    Command::new("kill")
        .args(["-TERM", &holder.id().to_string()])
        .status()
        .unwrap();
    assert_eq!(holder.wait().unwrap().code(), Some(130));
}

#[test]
fn two_runs_started_together_on_one_folder_one_wins_the_other_is_refused() {
    for round in 0..6 {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let o = out.to_str().unwrap();
        let args = run_args(o, "2048", &["--set", "ppo.eval_every=0"]);
        let a = spawn(&args);
        let b = spawn(&args);
        let ra = a.wait_with_output().unwrap();
        let rb = b.wait_with_output().unwrap();
        let codes = [ra.status.code(), rb.status.code()];
        let loser = if ra.status.success() { &rb } else { &ra };
        let err = String::from_utf8_lossy(&loser.stderr);
        assert!(
            codes.contains(&Some(0)) && codes.contains(&Some(2)),
            "round {round}: exit codes {codes:?}: {err}"
        );
        assert!(
            err.contains("in use by another workbench process") || err.contains("not empty"),
            "round {round}: {err}"
        );
        common::assert_complete_run(&out);
    }
}

#[test]
fn a_full_disk_is_an_error_naming_the_file_with_a_summary_saying_so() {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("tiny");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=600k", "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!(
            "skipped: cannot mount a tmpfs here (needs root); the full-disk path is untested"
        );
        return;
    }
    let out = mnt.join("run");
    let o = out.to_str().unwrap();
    let r = workbench(&run_args(o, "400000", &[]));
    let err = stderr(&r);
    let summary = RunDir::at(&out).read_summary();
    let temps = temp_files(&out);
    let _ = Command::new("umount").arg(&mnt).status();
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(
        err.contains("No space left on device") && err.contains(o),
        "names the file and the cause: {err}"
    );
    let s = summary.expect("a summary despite the full disk");
    assert_eq!(s.status, Status::Failed);
    assert!(s.error.unwrap().contains("No space left on device"));
    assert_eq!(temps, Vec::<String>::new(), "no temp files left behind");
}
