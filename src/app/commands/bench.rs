//! `workbench bench`: training, recording and environment throughput.

use std::sync::Arc;

use super::eval::policy_or_shipped;
use crate::app::bench;
use crate::app::cli::*;
use crate::app::run_dir::{self};
use crate::error::exit;
use crate::error::{Error, Result};
use crate::experiment::{self};

pub(crate) fn cmd_bench(cli: &Cli, b: &BenchCommand) -> Result<i32> {
    match b {
        BenchCommand::Train {
            experiment,
            iterations,
            set,
        } => {
            let exp = experiment::load(experiment, &cli.experiments_dir, set).map(Arc::new)?;
            let b = bench::train(&exp, (*iterations).max(1))?;
            println!("{}", b.report());
        }
        BenchCommand::Record {
            experiment,
            policy,
            repeats,
        } => {
            let exp = experiment::load(experiment, &cli.experiments_dir, &[]).map(Arc::new)?;
            let chosen = policy_or_shipped(policy.as_deref(), &exp)?;
            let (mut p, _) = run_dir::resolve_policy(&chosen, &exp, None)?;
            let b = bench::record(&exp, p.as_mut(), (*repeats).max(1))?;
            println!("{}", b.report());
        }
        BenchCommand::Env { steps, experiment } => {
            if *steps == 0 {
                return Err(Error::Usage("--steps must be >= 1".into()));
            }
            let names: Vec<String> = match experiment {
                Some(n) => vec![n.clone()],
                None => experiment::available(&cli.experiments_dir),
            };
            let exps = names
                .iter()
                .map(|n| experiment::load(n, &cli.experiments_dir, &[]).map(Arc::new))
                .collect::<Result<Vec<_>>>()?;
            println!(
                "{:<30} {:>12} {:>14} {:>14}",
                "experiment", "steps/s", "µs/step", "env µs/step"
            );
            for exp in &exps {
                let b = bench::env(exp, *steps);
                println!(
                    "{:<30} {:>12.0} {:>14.3} {:>14.3}",
                    b.experiment,
                    1e9 / b.ns_per_step,
                    b.ns_per_step / 1e3,
                    b.env_ns_per_step / 1e3
                );
            }
        }
    }
    Ok(exit::OK)
}
