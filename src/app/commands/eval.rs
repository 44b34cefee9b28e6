//! `workbench eval`: a policy on the experiment's test protocol (or repeated draws of it).

use std::path::Path;

use crate::agents;
use crate::app::cli::*;
use crate::app::recording::{EpisodeSelection, Recorder};
use crate::app::run_dir::{self, RunDir, SHIPPED_ROOT};
use crate::error::exit;
use crate::error::{Error, Result};
use crate::experiment::Experiment;
use crate::protocol::draws;

/// The policy named on the command line, or the experiment's shipped one.
pub(crate) fn policy_or_shipped(spec: Option<&str>, exp: &Experiment) -> Result<String> {
    match spec {
        Some(p) => Ok(p.to_string()),
        None => run_dir::shipped_policy(Path::new(SHIPPED_ROOT), &exp.scenario.name)
            .map(|d| d.path().display().to_string())
            .ok_or_else(|| {
                Error::Usage(format!(
                    "no shipped policy for `{}` in {SHIPPED_ROOT}/; pass --policy BASELINE|RUN_DIR \
                     (baselines: {})",
                    exp.scenario.name,
                    agents::baseline_names()
                ))
            }),
    }
}

pub(crate) fn cmd_eval(cli: &Cli, args: &EvalArgs) -> Result<i32> {
    let exp = load(&cli.experiments_dir, &args.exp)?;
    let chosen = policy_or_shipped(args.policy.as_deref(), &exp)?;
    let selection = match &args.record {
        Some(spec) => EpisodeSelection::parse(spec, exp.scenario.protocol_episodes())
            .map_err(|m| Error::Usage(format!("--record {spec}: {m}")))?,
        None => EpisodeSelection::All,
    };
    if args.draws == 0 || args.draws > draws::MAX_DRAWS {
        return Err(Error::Usage(format!(
            "--draws {}: must be within [1, {}]",
            args.draws,
            draws::MAX_DRAWS
        )));
    }
    if args.draws > 1 && !draws::is_random(&exp) {
        return Err(Error::Usage(format!(
            "--draws {}: the test protocol of `{}` has no randomness (fixed starts, mean \
             actions, no position noise, no intruders): every draw is the same",
            args.draws, exp.scenario.name
        )));
    }
    let live = args.viewer.live()?;
    let (mut policy, label) = run_dir::resolve_policy(&chosen, &exp, None)?;
    let (out, _lock) = RunDir::create_eval(&exp.scenario.name, &label, args.out.as_deref())?;
    let (all, summary, episodes) =
        draws::evaluate_draws(&exp, policy.as_mut(), args.draws, |k, s| {
            if args.draws > 1 && !cli.quiet {
                eprintln!(
                    "draw {}/{}: {} / {} successes",
                    k + 1,
                    args.draws,
                    s.successes,
                    s.episodes
                );
            }
        });
    println!("{}", summary.table());
    if args.draws > 1 {
        println!("{}", all.table());
        crate::app::output::write_json(&out.eval_draws(), &all)?;
    }
    crate::app::output::write_json(&out.eval_summary(), &summary)?;
    let mut recorder = Recorder::create(&out.eval_recording(), &exp, false, &live)?;
    recorder.log_selected_episodes(&exp, &episodes, &selection)?;
    recorder.finish()?;
    if !cli.quiet {
        println!("summary written to {}", out.eval_summary().display());
    }
    Ok(exit::OK)
}
