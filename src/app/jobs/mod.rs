//! How a study's training runs are executed: each run is one `workbench run … --continue`
//! process (a [`Job`]), and an [`Executor`] runs a batch of them — child processes on this
//! machine ([`LocalRunner`], the default) or one Slurm job array ([`SlurmRunner`]).
//!
//! A job's command line is the same whatever runs it, and `--continue` makes it safe to
//! start again: it resumes an unfinished run from its checkpoint, leaves a completed one
//! as it is, and starts a run that never wrote a checkpoint afresh. So a re-run of a study,
//! a Slurm requeue or a pre-empted task all pick up where the run stopped.

mod local;
mod slurm;

use std::path::PathBuf;

pub use local::LocalRunner;
pub use slurm::{SlurmOptions, SlurmRunner};

use crate::app::run_dir::RunDir;
use crate::error::Result;

/// One `workbench run` process of a study.
#[derive(Debug, Clone)]
pub struct Job {
    /// `<variant> seed <k>`, for messages.
    pub label: String,
    /// The run directory it trains into.
    pub dir: RunDir,
    /// Where its standard output and error go (next to its run directory).
    pub log: PathBuf,
    /// Arguments of the `workbench` binary.
    pub args: Vec<String>,
    /// Environment steps the run trains (for progress).
    pub steps: u64,
}

/// Where a batch of jobs stands when [`Runner::run`] returns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Every job ran to its end (successfully: failures are errors).
    Finished,
    /// Jobs were handed to a scheduler and are still queued or running; the message says
    /// what was submitted and how to collect the results later.
    Submitted(String),
}

/// Runs a batch of jobs.
pub trait Runner {
    /// Runs (or submits) every job; an error names every job that failed.
    fn run(&self, jobs: Vec<Job>) -> Result<Outcome>;
    /// What [`Runner::run`] would do, as text, without doing it (`--dry-run`).
    fn plan(&self, jobs: &[Job]) -> Result<String>;
}

/// Which runner a study uses (`--executor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Executor {
    /// Child processes on this machine, `--jobs` at a time.
    #[default]
    Local,
    /// One Slurm job array (`sbatch`), one task per run.
    Slurm,
}

/// Parses a seed list: `3`, `1-10`, `1,3,5-7` → ascending, distinct seeds (at most 10,000).
pub fn parse_seeds(spec: &str) -> std::result::Result<Vec<u64>, String> {
    let num = |p: &str| {
        p.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{}` is not a seed", p.trim()))
    };
    crate::app::ranges::parse(spec, num, 10_000)
        .map(|s| s.into_iter().collect())
        .map_err(|m| format!("`{spec}`: {m} (e.g. 1-10 or 1,3,5-7)"))
}

/// A seed list written back compactly: `1-3,7`.
pub fn seed_list(seeds: &[u64]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < seeds.len() {
        let mut j = i;
        while j + 1 < seeds.len() && seeds[j + 1] == seeds[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            seeds[i].to_string()
        } else {
            format!("{}-{}", seeds[i], seeds[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Quotes `s` for a POSIX shell (single quotes; a `'` inside becomes `'\''`).
pub(crate) fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+@%".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// A command line as a shell would read it back.
pub(crate) fn shell_line(exe: &str, args: &[String]) -> String {
    std::iter::once(shell_quote(exe))
        .chain(args.iter().map(|a| shell_quote(a)))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists() {
        assert_eq!(parse_seeds("1-4"), Ok(vec![1, 2, 3, 4]));
        assert_eq!(parse_seeds("7, 1-2,2"), Ok(vec![1, 2, 7]));
        assert_eq!(seed_list(&[1, 2, 3, 7, 9, 10]), "1-3,7,9-10");
        for bad in ["", "a", "3-1", "1-", "1-100000", "-2"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn shell_quoting_round_trips_through_sh() {
        let args: Vec<String> = [
            "plain",
            "with space",
            "it's",
            "a=b,c",
            "",
            "$HOME",
            "[1, 2]",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let line = shell_line(
            "printf",
            &[vec!["%s\\n".to_string()], args.clone()].concat(),
        );
        let out = std::process::Command::new("sh")
            .arg("-c")
            .arg(&line)
            .output()
            .unwrap();
        let got: Vec<String> = String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(str::to_string)
            .collect();
        assert_eq!(got, args);
    }
}
