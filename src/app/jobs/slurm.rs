//! The Slurm executor: a batch of jobs becomes one job array, one task per run, submitted
//! with `sbatch`. The tasks run this same binary with the same arguments as the local
//! executor, into the same run directories, so the output folder must be on a filesystem
//! the cluster's nodes share with the submitting machine (and so must the binary and the
//! experiment files).
//!
//! What the executor keeps in `<out>/slurm/`:
//!
//! | file | what |
//! | --- | --- |
//! | `submissions.json` | every array submitted: its job id and which run each task trains |
//! | `array-<n>.sh` | the batch script of the n-th submission |
//! | `array-<n>-<task>.out` | Slurm's own output of a task (the run's log is next to the run) |
//!
//! Pre-emption and time limits: every task asks for `USR1` [`SlurmOptions::warning_s`]
//! seconds before its limit (`--signal=B:USR1@…`); the batch script passes it on to the
//! training as `SIGTERM`, which checkpoints and exits, and then requeues the task
//! (`scontrol requeue`), which resumes from the checkpoint (`run --continue`). `scancel`
//! sends `SIGTERM` too, so a cancelled run is resumable by running the study again.
//!
//! Without slurmdbd there is no `sacct`: tasks are followed through `squeue`, and how a run
//! ended is read from its own run directory.

use std::collections::{BTreeMap, BTreeSet};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::{Job, Outcome, Runner, shell_line, shell_quote};
use crate::app::output::{atomic_write, prepare_dir, write_json};
use crate::app::run_dir::{RunDir, Status};
use crate::error::{Error, Result};

/// How tasks are requested from Slurm (`compare|run --executor slurm …`).
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    /// `--partition`; `None`: the cluster's default partition.
    pub partition: Option<String>,
    /// `--time` limit per task, in Slurm's format (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH`,
    /// `D-HH:MM`, `D-HH:MM:SS`); `None`: the partition's default.
    pub time: Option<String>,
    /// `--mem` per task (`4G`, `500M`, …); `None`: the cluster's default.
    pub mem: Option<String>,
    /// `--cpus-per-task`; also each training's `run.threads` unless set.
    pub cpus_per_task: usize,
    /// Seconds before the time limit at which a task checkpoints and requeues itself.
    pub warning_s: u64,
    /// Further `sbatch` arguments, passed as given (e.g. `--qos=long`, `--account=uas`).
    pub sbatch_args: Vec<String>,
    /// Follow the array until every task has ended (else: submit and return).
    pub wait: bool,
    /// At most this many tasks of the array running at once (`--array=…%N`).
    pub max_running: Option<usize>,
    /// Seconds between two looks at the queue while following it.
    pub poll_s: f64,
}

impl Default for SlurmOptions {
    /// One CPU per task, the cluster's default partition, time and memory, the warning
    /// signal 120 s before the limit, no limit of running tasks, following the array with
    /// a look every 5 s.
    fn default() -> Self {
        SlurmOptions {
            partition: None,
            time: None,
            mem: None,
            cpus_per_task: 1,
            warning_s: 120,
            sbatch_args: Vec::new(),
            wait: true,
            max_running: None,
            poll_s: 5.0,
        }
    }
}

/// Seconds of a Slurm time limit (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH`, `D-HH:MM`,
/// `D-HH:MM:SS`), as `sbatch --time` reads it.
pub fn parse_time_limit(s: &str) -> std::result::Result<u64, String> {
    let bad = || {
        format!("`{s}` is not a Slurm time limit (MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS)")
    };
    let num = |p: &str| -> std::result::Result<u64, String> {
        if p.is_empty() || !p.bytes().all(|b| b.is_ascii_digit()) || p.len() > 9 {
            return Err(bad());
        }
        p.parse().map_err(|_| bad())
    };
    let (days, rest) = match s.split_once('-') {
        Some((d, r)) => (Some(num(d)?), r),
        None => (None, s),
    };
    let parts = rest
        .split(':')
        .map(num)
        .collect::<std::result::Result<Vec<u64>, String>>()?;
    let secs = match (days, parts.as_slice()) {
        (None, [m]) => m * 60,
        (None, [m, s]) => m * 60 + s,
        (None, [h, m, s]) => h * 3600 + m * 60 + s,
        (Some(d), [h]) => d * 86400 + h * 3600,
        (Some(d), [h, m]) => d * 86400 + h * 3600 + m * 60,
        (Some(d), [h, m, s]) => d * 86400 + h * 3600 + m * 60 + s,
        _ => return Err(bad()),
    };
    if secs == 0 {
        return Err(format!("`{s}`: a time limit must be above 0"));
    }
    Ok(secs)
}

/// Checks a `--mem` value: a whole number with an optional K, M, G or T suffix.
pub fn check_mem(s: &str) -> std::result::Result<(), String> {
    let digits = s.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    let suffix = s.len() - digits.len();
    if digits.is_empty()
        || suffix > 1
        || !digits.bytes().all(|b| b.is_ascii_digit())
        || digits.parse::<u64>().map_or(true, |n| n == 0)
    {
        return Err(format!(
            "`{s}` is not a memory size (a whole number above 0 with an optional K, M, G or T suffix)"
        ));
    }
    Ok(())
}

impl SlurmOptions {
    /// Validates the options before anything is submitted (`Error::Usage` naming the flag).
    pub fn validate(&self) -> Result<()> {
        let usage = |m: String| Err(Error::Usage(m));
        if self.cpus_per_task == 0 || self.cpus_per_task > 4096 {
            return usage(format!(
                "--cpus-per-task {}: must be 1 to 4096",
                self.cpus_per_task
            ));
        }
        if let Some(t) = &self.time {
            let secs = parse_time_limit(t).map_err(|m| Error::Usage(format!("--time: {m}")))?;
            if secs <= self.warning_s {
                return usage(format!(
                    "--time {t} ({secs} s) leaves no time before the checkpoint warning \
                     {} s before the limit (--checkpoint-warning)",
                    self.warning_s
                ));
            }
        }
        if let Some(m) = &self.mem {
            check_mem(m).map_err(|m| Error::Usage(format!("--mem: {m}")))?;
        }
        if self.warning_s == 0 || self.warning_s > 65535 {
            return usage(format!(
                "--checkpoint-warning {}: must be 1 to 65535 s (Slurm's limit)",
                self.warning_s
            ));
        }
        for (flag, v) in [("--partition", &self.partition)] {
            if let Some(v) = v
                && (v.is_empty() || v.chars().any(|c| c.is_whitespace() || c == ','))
            {
                return usage(format!("{flag} `{v}`: not a partition name"));
            }
        }
        for a in &self.sbatch_args {
            if !a.starts_with('-') {
                return usage(format!(
                    "--sbatch-arg `{a}`: pass sbatch options as one word each, e.g. \
                     --sbatch-arg=--qos=long"
                ));
            }
            if ["--array", "--parsable", "--wrap"]
                .iter()
                .any(|f| a == f || a.starts_with(&format!("{f}=")))
            {
                return usage(format!(
                    "--sbatch-arg `{a}`: the executor sets this option itself"
                ));
            }
        }
        if !(self.poll_s > 0.0 && self.poll_s <= 3600.0) {
            return usage(format!(
                "poll interval {} s: must be in (0, 3600]",
                self.poll_s
            ));
        }
        Ok(())
    }
}

/// One submitted array, as recorded in `submissions.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct Submission {
    /// Slurm's job id of the array.
    array_id: String,
    /// The batch script.
    script: PathBuf,
    /// When it was submitted (RFC 3339).
    submitted: String,
    /// The run directory of task `i`.
    tasks: Vec<PathBuf>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
struct Submissions {
    submissions: Vec<Submission>,
}

/// Submits jobs as a Slurm array and (optionally) follows it.
pub struct SlurmRunner {
    /// The `workbench` binary the tasks run (an absolute path on the shared filesystem).
    pub exe: PathBuf,
    /// The array's job name.
    pub name: String,
    /// The executor's own folder (`<out>/slurm`).
    pub state_dir: PathBuf,
    /// How tasks are requested.
    pub opts: SlurmOptions,
    /// No progress output.
    pub quiet: bool,
}

/// A task in the queue: pending, running, requeued, …
#[derive(Debug, Clone, PartialEq, Eq)]
struct Queued {
    array_id: String,
    task: usize,
    state: String,
}

fn command_error(what: &str, e: std::io::Error) -> Error {
    Error::Runtime(format!(
        "{what}: {e} (--executor slurm needs the Slurm client commands sbatch, squeue and \
         scontrol on PATH)"
    ))
}

impl SlurmRunner {
    fn submissions_file(&self) -> PathBuf {
        self.state_dir.join("submissions.json")
    }

    fn read_submissions(&self) -> Result<Submissions> {
        let path = self.submissions_file();
        if !path.is_file() {
            return Ok(Submissions::default());
        }
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::Parse {
            origin: path.display().to_string(),
            message: e.to_string(),
        })
    }

    /// The tasks of `arrays` still in the queue (pending, running, requeued, completing).
    fn queued(&self, arrays: &BTreeSet<String>) -> Result<Vec<Queued>> {
        if arrays.is_empty() {
            return Ok(Vec::new());
        }
        // Every own job, arrays expanded to one line per task; filtered here, because
        // `squeue -j` fails outright once one of the ids has left the controller's memory.
        let out = Command::new("squeue")
            .args(["--me", "-h", "-r", "-o", "%i|%T"])
            .output()
            .map_err(|e| command_error("running squeue", e))?;
        if !out.status.success() {
            return Err(Error::Runtime(format!(
                "squeue failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let mut queued = Vec::new();
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            let Some((id, state)) = line.trim().split_once('|') else {
                continue;
            };
            let Some((array, task)) = id.split_once('_') else {
                continue;
            };
            if !arrays.contains(array) {
                continue;
            }
            // A pending array not yet split is one line `<id>_[0-3]`.
            let list = task.trim_start_matches('[').trim_end_matches(']');
            let list = list.split('%').next().unwrap_or("");
            let num = |p: &str| p.trim().parse::<u64>().map_err(|e| e.to_string());
            let tasks = crate::app::ranges::parse(list, num, u64::MAX).unwrap_or_default();
            for t in tasks {
                queued.push(Queued {
                    array_id: array.to_string(),
                    task: t as usize,
                    state: state.to_string(),
                });
            }
        }
        Ok(queued)
    }

    /// The run directories of the submitted tasks still in the queue, with their task ids
    /// and states.
    fn queued_dirs(&self, subs: &Submissions) -> Result<BTreeMap<PathBuf, (String, String)>> {
        let known: BTreeSet<String> = subs
            .submissions
            .iter()
            .map(|s| s.array_id.clone())
            .collect();
        let mut dirs = BTreeMap::new();
        for q in self.queued(&known)? {
            if let Some(s) = subs.submissions.iter().find(|s| s.array_id == q.array_id)
                && let Some(d) = s.tasks.get(q.task)
            {
                dirs.insert(d.clone(), (format!("{}_{}", q.array_id, q.task), q.state));
            }
        }
        Ok(dirs)
    }

    /// The `sbatch` arguments of an array of `n` tasks whose script is `script`.
    fn sbatch_args(&self, n: usize, script: &Path, index: usize) -> Result<Vec<String>> {
        let cwd = std::env::current_dir()
            .map_err(|e| Error::Runtime(format!("reading the working directory: {e}")))?;
        let o = &self.opts;
        let mut args = vec![
            "--parsable".to_string(),
            format!("--job-name={}", self.name),
            match o.max_running {
                Some(k) => format!("--array=0-{}%{k}", n - 1),
                None => format!("--array=0-{}", n - 1),
            },
            format!("--cpus-per-task={}", o.cpus_per_task),
            format!("--chdir={}", cwd.display()),
            format!(
                "--output={}",
                self.state_dir
                    .join(format!("array-{index}-%a.out"))
                    .display()
            ),
            "--open-mode=append".to_string(),
            "--requeue".to_string(),
            format!("--signal=B:USR1@{}", o.warning_s),
        ];
        if let Some(p) = &o.partition {
            args.push(format!("--partition={p}"));
        }
        if let Some(t) = &o.time {
            args.push(format!("--time={t}"));
        }
        if let Some(m) = &o.mem {
            args.push(format!("--mem={m}"));
        }
        args.extend(o.sbatch_args.iter().cloned());
        args.push(script.display().to_string());
        Ok(args)
    }

    /// The batch script: task `i` runs `jobs[i]`, its output appended to the job's log.
    fn script(&self, jobs: &[Job]) -> String {
        let exe = shell_quote(&self.exe.display().to_string());
        let mut s = String::new();
        s.push_str("#!/bin/bash\n");
        s.push_str(
            "# Written by workbench (--executor slurm): one array task per training run.\n\
             # Every task runs `workbench run ... --continue`: a requeued or re-submitted task\n\
             # resumes its run from the checkpoint, a completed run is left as it is.\n\
             # USR1 (sbatch --signal=B:USR1@...) before the time limit: checkpoint, requeue.\n\
             # TERM (scancel, pre-emption): checkpoint and stop; the run stays resumable.\n",
        );
        s.push_str("set -u\n");
        s.push_str("case \"${SLURM_ARRAY_TASK_ID:?not a Slurm array task}\" in\n");
        for (i, j) in jobs.iter().enumerate() {
            s.push_str(&format!(
                "    {i}) log={}\n       set -- {} ;;\n",
                shell_quote(&j.log.display().to_string()),
                j.args
                    .iter()
                    .map(|a| shell_quote(a))
                    .collect::<Vec<_>>()
                    .join(" ")
            ));
        }
        s.push_str(
            "    *) echo \"no task $SLURM_ARRAY_TASK_ID in this array\" >&2; exit 2 ;;\nesac\n",
        );
        s.push_str(&format!(
            "task=\"${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}\"\n\
             echo \"== slurm task $task on $(hostname), start $(( ${{SLURM_RESTART_COUNT:-0}} + 1 )), $(date -u +%FT%TZ)\" >> \"$log\"\n\
             {exe} \"$@\" >> \"$log\" 2>&1 &\n\
             child=$!\n\
             requeue=0\n\
             trap 'requeue=1; kill -TERM \"$child\" 2> /dev/null' USR1\n\
             trap 'kill -TERM \"$child\" 2> /dev/null' TERM\n\
             while :; do\n\
             \x20   wait \"$child\"; rc=$?\n\
             \x20   kill -0 \"$child\" 2> /dev/null || break\n\
             done\n\
             echo \"== slurm task $task: workbench exited with $rc, $(date -u +%FT%TZ)\" >> \"$log\"\n\
             if [ \"$requeue\" = 1 ] && [ \"$rc\" = 130 ]; then\n\
             \x20   echo \"== slurm task $task: time limit near, checkpointed; requeueing\" >> \"$log\"\n\
             \x20   scontrol requeue \"$task\"\n\
             fi\n\
             exit \"$rc\"\n"
        ));
        s
    }

    /// Submits `jobs` as one array; returns its job id.
    fn submit(&self, jobs: &[Job], subs: &mut Submissions) -> Result<String> {
        prepare_dir(&self.state_dir)?;
        let index = subs.submissions.len() + 1;
        let script = self.state_dir.join(format!("array-{index}.sh"));
        atomic_write(&script, self.script(jobs).as_bytes())?;
        let args = self.sbatch_args(jobs.len(), &script, index)?;
        let out = Command::new("sbatch")
            .args(&args)
            .output()
            .map_err(|e| command_error("running sbatch", e))?;
        if !out.status.success() {
            return Err(Error::Runtime(format!(
                "sbatch refused the array ({}): {}\n(the command: {})",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim(),
                shell_line("sbatch", &args)
            )));
        }
        let stdout = String::from_utf8_lossy(&out.stdout);
        // `--parsable`: `<job id>` or `<job id>;<cluster>`.
        let id = stdout
            .trim()
            .split(';')
            .next()
            .filter(|id| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit()))
            .ok_or_else(|| {
                Error::Runtime(format!("sbatch printed no job id: `{}`", stdout.trim()))
            })?
            .to_string();
        subs.submissions.push(Submission {
            array_id: id.clone(),
            script,
            submitted: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
            tasks: jobs.iter().map(|j| j.dir.path().to_path_buf()).collect(),
        });
        write_json(&self.submissions_file(), subs)?;
        Ok(id)
    }

    /// Follows the queue until no task of `arrays` is left in it, with a bar over the
    /// runs' trained steps (a line every 30 s when the output is not a terminal).
    /// Returns false when interrupted (Ctrl-C): the tasks keep running.
    fn follow(&self, jobs: &[Job], arrays: &BTreeSet<String>) -> Result<bool> {
        crate::app::interrupt::install_interrupt_handler();
        let total: u64 = jobs.iter().map(|j| j.steps).sum();
        let terminal = std::io::stderr().is_terminal();
        let bar = crate::app::progress::steps_bar(total, 0, self.quiet || !terminal, false);
        let mut last_line: Option<Instant> = None;
        let start = Instant::now();
        loop {
            let queued = self.queued(arrays)?;
            let trained: u64 = jobs
                .iter()
                .map(|j| trained_steps(&j.dir).min(j.steps))
                .sum();
            let running = queued.iter().filter(|q| q.state == "RUNNING").count();
            let done = jobs.iter().filter(|j| j.dir.is_completed()).count();
            let msg = format!(
                "{done}/{} runs complete, {running} running, {} queued",
                jobs.len(),
                queued.len() - running
            );
            bar.set_position(trained);
            bar.set_message(msg.clone());
            if !self.quiet && !terminal && last_line.is_none_or(|t| t.elapsed().as_secs() >= 30) {
                eprintln!(
                    "[slurm {:>6.0} s] {trained}/{total} steps, {msg}",
                    start.elapsed().as_secs_f64()
                );
                last_line = Some(Instant::now());
            }
            if queued.is_empty() {
                bar.finish_and_clear();
                return Ok(true);
            }
            let until = Instant::now() + Duration::from_secs_f64(self.opts.poll_s);
            while Instant::now() < until {
                if crate::app::interrupt::interrupted() {
                    bar.abandon();
                    return Ok(false);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

/// Steps a run has trained so far (its training log's last row), 0 before the first.
fn trained_steps(dir: &RunDir) -> u64 {
    dir.read_log()
        .ok()
        .and_then(|rows| rows.last().map(|r| r.step))
        .unwrap_or(0)
}

/// Why a job that left the queue did not complete, from its run directory.
fn failure(job: &Job) -> String {
    let why = match job.dir.read_summary() {
        Ok(s) => match s.status {
            Status::Interrupted => format!(
                "stopped at step {} (cancelled, pre-empted or out of time) — resumable: run the \
                 same command again",
                s.steps
            ),
            Status::Failed => format!("failed: {}", s.error.unwrap_or_default()),
            Status::Completed => "completed without its evaluation summary".to_string(),
        },
        Err(_) => "ended before its first iteration".to_string(),
    };
    format!("{} {why} (see {})", job.label, job.log.display())
}

impl Runner for SlurmRunner {
    fn run(&self, jobs: Vec<Job>) -> Result<Outcome> {
        self.opts.validate()?;
        if jobs.is_empty() {
            return Ok(Outcome::Finished);
        }
        let mut subs = self.read_submissions()?;
        let in_queue = self.queued_dirs(&subs)?;
        let (waiting, fresh): (Vec<&Job>, Vec<&Job>) = jobs
            .iter()
            .partition(|j| in_queue.contains_key(j.dir.path()));
        let mut arrays: BTreeSet<String> = waiting
            .iter()
            .filter_map(|j| {
                in_queue
                    .get(j.dir.path())
                    .map(|(t, _)| t.split('_').next().unwrap_or("").to_string())
            })
            .collect();
        let mut said = Vec::new();
        if !waiting.is_empty() {
            said.push(format!(
                "{} runs already in the queue ({})",
                waiting.len(),
                arrays.iter().cloned().collect::<Vec<_>>().join(", ")
            ));
        }
        if !fresh.is_empty() {
            let fresh: Vec<Job> = fresh.into_iter().cloned().collect();
            let id = self.submit(&fresh, &mut subs)?;
            said.push(format!("submitted array job {id} ({} tasks)", fresh.len()));
            arrays.insert(id);
        }
        println!("slurm: {}", said.join("; "));
        if !self.opts.wait {
            return Ok(Outcome::Submitted(format!(
                "{}; run the same command again to collect the results (it submits only runs \
                 that are neither complete nor queued)",
                said.join("; ")
            )));
        }
        if !self.follow(&jobs, &arrays)? {
            return Ok(Outcome::Submitted(format!(
                "stopped following the queue; arrays {} keep running: run the same command \
                 again to collect the results",
                arrays.into_iter().collect::<Vec<_>>().join(", ")
            )));
        }
        let failed: Vec<String> = jobs
            .iter()
            .filter(|j| !j.dir.is_completed())
            .map(failure)
            .collect();
        if failed.is_empty() {
            Ok(Outcome::Finished)
        } else {
            Err(Error::Runtime(format!(
                "{} of {} runs did not complete: {}",
                failed.len(),
                jobs.len(),
                failed.join("; ")
            )))
        }
    }

    fn plan(&self, jobs: &[Job]) -> Result<String> {
        self.opts.validate()?;
        let subs = self.read_submissions()?;
        // A dry run on a machine without Slurm still shows the script.
        let in_queue = self.queued_dirs(&subs).unwrap_or_default();
        let fresh: Vec<Job> = jobs
            .iter()
            .filter(|j| !in_queue.contains_key(j.dir.path()))
            .cloned()
            .collect();
        let mut text = String::new();
        for j in jobs {
            if let Some((task, state)) = in_queue.get(j.dir.path()) {
                text.push_str(&format!(
                    "  {}: in the queue as {task} ({state})\n",
                    j.label
                ));
            }
        }
        if fresh.is_empty() {
            text.push_str("nothing to submit\n");
            return Ok(text);
        }
        let index = subs.submissions.len() + 1;
        let script = self.state_dir.join(format!("array-{index}.sh"));
        text.push_str(&format!(
            "would submit one array of {} tasks:\n",
            fresh.len()
        ));
        for (i, j) in fresh.iter().enumerate() {
            text.push_str(&format!(
                "  task {i}: {} → {}\n",
                j.label,
                j.dir.path().display()
            ));
        }
        text.push_str(&format!(
            "\n$ {}\n\n--- {}\n{}",
            shell_line("sbatch", &self.sbatch_args(fresh.len(), &script, index)?),
            script.display(),
            self.script(&fresh)
        ));
        Ok(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_read_as_slurm_reads_them() {
        assert_eq!(parse_time_limit("30"), Ok(1800));
        assert_eq!(parse_time_limit("30:15"), Ok(1815));
        assert_eq!(parse_time_limit("2:00:00"), Ok(7200));
        assert_eq!(parse_time_limit("1-12"), Ok(129_600));
        assert_eq!(parse_time_limit("1-0:30"), Ok(88_200));
        assert_eq!(parse_time_limit("1-00:00:01"), Ok(86_401));
        for bad in ["", "1:2:3:4", "a", "-1", "1-", "0", "1.5", "1-2:3:4:5"] {
            assert!(parse_time_limit(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn memory_sizes() {
        for ok in ["4G", "500M", "1024", "2t"] {
            assert!(check_mem(ok).is_ok(), "{ok}");
        }
        for bad in ["", "G", "0", "4GB", "1.5G", "-1G"] {
            assert!(check_mem(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_time_limit_must_leave_room_for_the_warning() {
        let o = SlurmOptions {
            time: Some("2".into()),
            ..SlurmOptions::default()
        };
        assert!(
            o.validate()
                .unwrap_err()
                .to_string()
                .contains("--checkpoint-warning")
        );
        let o = SlurmOptions {
            time: Some("10".into()),
            ..SlurmOptions::default()
        };
        assert!(o.validate().is_ok());
    }
}
