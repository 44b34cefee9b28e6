//! How a comparison's training jobs run: behind the [`Runner`] interface, so that another
//! executor (a cluster scheduler) can stand beside the local process pool.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;

use crate::app::run_dir::RunDir;
use crate::error::{Error, Result};

/// One `workbench run` process of a comparison.
#[derive(Debug, Clone)]
pub struct Job {
    /// `<variant> seed <k>`, for messages.
    pub label: String,
    /// The run directory it trains into.
    pub dir: RunDir,
    /// Where its standard output and error go.
    pub log: PathBuf,
    /// Arguments of the `workbench` binary.
    pub args: Vec<String>,
}

/// Runs a batch of jobs to their end.
pub trait Runner {
    /// Runs every job; an error names every job that failed.
    fn run(&self, jobs: Vec<Job>) -> Result<()>;
}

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
    fn run(&self, jobs: Vec<Job>) -> Result<()> {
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
            Ok(())
        } else {
            Err(Error::Runtime(format!(
                "training failed: {}",
                failures.join("; ")
            )))
        }
    }
}
