//! Where `workbench run` starts: a new run, the run in a folder continued, or nothing to do —
//! decided from the command and the folder before any training, and tested without the
//! binary. `--resume DIR` continues DIR; `--continue --out DIR` continues the run DIR holds
//! when it is the same run (the same config.toml but for the thread count, the same seed),
//! says so when it is complete already, and starts afresh in a DIR that holds no started run.

use std::path::{Path, PathBuf};

use crate::app::run_dir::RunDir;
use crate::error::{Error, Result};
use crate::experiment;

/// What `workbench run` was asked.
#[derive(Debug, Clone, Copy)]
pub struct Request<'a> {
    /// Experiment name or path.
    pub experiment: &'a str,
    /// Folder of experiment files.
    pub experiments_dir: &'a Path,
    /// `--set` overrides.
    pub set: &'a [String],
    /// `--steps`.
    pub steps: Option<u64>,
    /// `--seed`.
    pub seed: u64,
    /// `--out`.
    pub out: Option<&'a Path>,
    /// `--resume`.
    pub resume: Option<&'a Path>,
    /// `--continue`.
    pub continue_run: bool,
}

/// Where a run starts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunStart {
    /// A new run (in `--out`, or a fresh folder under `recordings/`).
    Fresh,
    /// The run in this folder, continued from its checkpoint.
    Resume(PathBuf),
    /// `--continue` found this same run complete: nothing to do.
    Complete(PathBuf),
}

impl Request<'_> {
    /// `--steps` as an override of `run.total_timesteps` (what a resumed run takes).
    pub fn steps_override(&self) -> Vec<String> {
        self.steps
            .map(|n| format!("run.total_timesteps={n}"))
            .into_iter()
            .collect()
    }

    /// The `--set` overrides, then `--steps` (what a fresh run takes).
    pub fn overrides(&self) -> Vec<String> {
        let mut set = self.set.to_vec();
        set.extend(self.steps_override());
        set
    }
}

/// Decides where the run starts. With `--continue` into a folder that holds no started run,
/// the folder's leftovers of an attempt that never started are cleared first.
pub fn decide(req: &Request) -> Result<RunStart> {
    if let Some(path) = req.resume {
        return Ok(RunStart::Resume(path.to_path_buf()));
    }
    let (true, Some(out)) = (req.continue_run, req.out) else {
        return Ok(RunStart::Fresh);
    };
    let dir = RunDir::at(out);
    if !(dir.has_checkpoint() || dir.is_completed()) {
        dir.clear_unstarted()?;
        return Ok(RunStart::Fresh);
    }
    let (mut asked, _) = crate::app::budget::apply(experiment::load(
        req.experiment,
        req.experiments_dir,
        &req.overrides(),
    )?)?;
    let stored = dir.read_experiment()?;
    // The thread count never changes results: a study may continue a run with another
    // share of the cores.
    asked.run.threads = stored.run.threads;
    let seed = dir.read_summary().map(|s| s.seed).ok();
    if asked.to_toml() != stored.to_toml() || seed.is_some_and(|s| s != req.seed) {
        return Err(Error::Usage(format!(
            "{} holds another run (its config.toml or seed differ from this command's): \
             --continue only continues the same run",
            out.display()
        )));
    }
    Ok(if dir.is_completed() {
        RunStart::Complete(out.to_path_buf())
    } else {
        RunStart::Resume(out.to_path_buf())
    })
}

/// What a resumed run of `trained` steps does with `--steps`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extension {
    /// Trains on to its stored budget (or the larger `--steps`) as an unfinished run.
    Continue,
    /// A completed run extended to this many steps (its summaries are rewritten).
    Extend(u64),
}

/// The rule for `--steps` on a resumed run: a completed run is never modified unless
/// `--steps` extends it; `--steps` never shrinks a run.
pub fn extension(
    path: &Path,
    trained: u64,
    steps: Option<u64>,
    completed: bool,
) -> Result<Extension> {
    match steps {
        Some(n) if n < trained || (n == trained && completed) => Err(Error::Usage(format!(
            "{} has trained {trained} steps already: --steps {n} would not extend it \
             (pass more than {trained})",
            path.display()
        ))),
        Some(n) if completed => Ok(Extension::Extend(n)),
        None if completed => Err(Error::Usage(format!(
            "{} is a completed run ({trained} steps) and is never modified: pass --steps N \
             with N above {trained} to extend it, or train a new run",
            path.display()
        ))),
        _ => Ok(Extension::Continue),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request<'a>(out: &'a Path, set: &'a [String], seed: u64) -> Request<'a> {
        Request {
            experiment: "static_circle",
            experiments_dir: Path::new("no-such-dir"),
            set,
            steps: None,
            seed,
            out: Some(out),
            resume: None,
            continue_run: true,
        }
    }

    /// A folder holding a started run of `set` and `seed`: its config, a checkpoint, and a
    /// summary saying whether it completed.
    fn started(dir: &Path, set: &[String], seed: u64, completed: bool) {
        let exp = experiment::load("static_circle", Path::new("no-such-dir"), set).unwrap();
        std::fs::write(dir.join(RunDir::CONFIG), exp.to_toml()).unwrap();
        std::fs::write(dir.join(RunDir::CHECKPOINT), b"a checkpoint").unwrap();
        let status = if completed {
            "completed"
        } else {
            "interrupted"
        };
        let summary = serde_json::json!({
            "experiment": "static_circle", "seed": seed, "status": status, "steps": 512,
            "iterations": 1, "wall_time_s": 1.0, "final_log": null, "error": null,
            "eval_successes": null, "eval_episodes": null, "best_step": null,
            "best_eval_successes": null, "eval_time_s": null,
        });
        let run = RunDir::at(dir);
        std::fs::write(run.run_summary(), summary.to_string()).unwrap();
        if completed {
            std::fs::write(run.eval_summary(), b"{}").unwrap();
        }
    }

    #[test]
    fn continue_resumes_the_same_run_finishes_nothing_twice_and_refuses_another() {
        let set = vec!["ppo.num_envs=4".to_string()];
        let d = tempfile::tempdir().unwrap();
        // Nothing started: a fresh run, the folder's leftovers cleared.
        std::fs::write(d.path().join(".train_log.csv.tmp-1"), b"").unwrap();
        assert_eq!(
            decide(&request(d.path(), &set, 1)).unwrap(),
            RunStart::Fresh
        );
        assert!(!d.path().join(".train_log.csv.tmp-1").exists());
        // A started run of the same command resumes, whatever the thread count.
        started(d.path(), &set, 1, false);
        let threads = vec!["ppo.num_envs=4".to_string(), "run.threads=1".to_string()];
        assert_eq!(
            decide(&request(d.path(), &threads, 1)).unwrap(),
            RunStart::Resume(d.path().to_path_buf())
        );
        // Another seed or another config is another run.
        let e = decide(&request(d.path(), &set, 2)).unwrap_err().to_string();
        assert!(e.contains("holds another run"), "{e}");
        let e = decide(&request(d.path(), &[], 1)).unwrap_err().to_string();
        assert!(e.contains("holds another run"), "{e}");
        // Complete: nothing to do.
        started(d.path(), &set, 1, true);
        assert_eq!(
            decide(&request(d.path(), &set, 1)).unwrap(),
            RunStart::Complete(d.path().to_path_buf())
        );
        // --resume names its folder; no --continue is a fresh run.
        let mut r = request(d.path(), &set, 1);
        r.resume = Some(Path::new("elsewhere"));
        assert_eq!(decide(&r).unwrap(), RunStart::Resume("elsewhere".into()));
        r.resume = None;
        r.continue_run = false;
        assert_eq!(decide(&r).unwrap(), RunStart::Fresh);
    }

    #[test]
    fn steps_extend_a_completed_run_and_never_shrink_one() {
        let p = Path::new("run");
        assert_eq!(extension(p, 512, None, false).unwrap(), Extension::Continue);
        assert_eq!(
            extension(p, 512, Some(1024), false).unwrap(),
            Extension::Continue
        );
        assert_eq!(
            extension(p, 512, Some(1024), true).unwrap(),
            Extension::Extend(1024)
        );
        for (steps, completed) in [(Some(256), false), (Some(512), true), (None, true)] {
            assert!(
                extension(p, 512, steps, completed).is_err(),
                "{steps:?} {completed}"
            );
        }
        assert!(extension(p, 512, Some(512), false).is_ok());
    }
}
