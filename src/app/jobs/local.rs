//! The default executor: child processes of this binary on this machine.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;

use super::{Job, Outcome, Runner, shell_line};
use crate::error::{Error, Result};

/// Child processes of this binary on this machine, at most `jobs` at once.
pub struct LocalRunner {
    /// The `workbench` binary.
    pub exe: PathBuf,
    /// Processes at once.
    pub jobs: usize,
    /// No progress lines.
    pub quiet: bool,
}

impl LocalRunner {
    fn run_one(&self, job: &Job) -> std::result::Result<(), String> {
        let log = std::fs::File::create(&job.log)
            .map_err(|e| format!("{}: {}: {e}", job.label, job.log.display()))?;
        let err = log
            .try_clone()
            .map_err(|e| format!("{}: {}: {e}", job.label, job.log.display()))?;
        if !self.quiet {
            println!("training {} → {}", job.label, job.dir.path().display());
        }
        let status = Command::new(&self.exe)
            .args(&job.args)
            .stdout(log)
            .stderr(err)
            .status()
            .map_err(|e| format!("{}: starting {}: {e}", job.label, self.exe.display()))?;
        if status.success() {
            Ok(())
        } else {
            Err(format!(
                "{} exited with {status} (see {})",
                job.label,
                job.log.display()
            ))
        }
    }
}

impl Runner for LocalRunner {
    /// A pool of `jobs` threads, each taking the next job and waiting for its process.
    fn run(&self, jobs: Vec<Job>) -> Result<Outcome> {
        let queue = Mutex::new(jobs.into_iter().collect::<VecDeque<Job>>());
        let failures = Mutex::new(Vec::new());
        std::thread::scope(|s| {
            for _ in 0..self.jobs.max(1) {
                s.spawn(|| {
                    loop {
                        let next = queue.lock().expect("queue lock").pop_front();
                        let Some(job) = next else { break };
                        if let Err(m) = self.run_one(&job) {
                            failures.lock().expect("failures lock").push(m);
                        }
                    }
                });
            }
        });
        let failures = failures.into_inner().expect("failures lock");
        if failures.is_empty() {
            Ok(Outcome::Finished)
        } else {
            Err(Error::Runtime(format!(
                "training failed: {}",
                failures.join("; ")
            )))
        }
    }

    fn plan(&self, jobs: &[Job]) -> Result<String> {
        let mut text = format!(
            "{} runs on this machine, {} at a time:\n",
            jobs.len(),
            self.jobs.max(1)
        );
        for j in jobs {
            text.push_str(&format!(
                "  {}: {} > {}\n",
                j.label,
                shell_line(&self.exe.display().to_string(), &j.args),
                j.log.display()
            ));
        }
        Ok(text)
    }
}
