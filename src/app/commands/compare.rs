//! `workbench compare`: variants × seeds, one table, figures and recording.

use std::path::Path;

use super::run::run_study;
use crate::app::cli::*;
use crate::app::run_dir;
use crate::error::{Error, Result};

pub(crate) fn cmd_compare(cli: &Cli, args: &CompareArgs) -> Result<i32> {
    use crate::app::study::{self, ComparePlan};
    let mut base_set = Vec::new();
    let mut variants = Vec::new();
    let mut label = "variants".to_string();
    let experiment = match &args.variants_file {
        Some(f) => {
            let (exp, set, vs) = study::read_variants_file(f)?;
            if let Some(e) = &args.experiment
                && *e != exp
            {
                return Err(Error::Usage(format!(
                    "{} compares `{exp}`, not `{e}`",
                    f.display()
                )));
            }
            base_set = set;
            variants = vs;
            label = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or(label);
            exp
        }
        None => args.experiment.clone().ok_or_else(|| {
            Error::Usage("compare: name an experiment or pass --variants FILE".into())
        })?,
    };
    base_set.extend(args.set.iter().cloned());
    for v in &args.variants {
        variants.push(study::parse_variant(v)?);
    }
    let out = args.out.clone().unwrap_or_else(|| {
        Path::new(run_dir::OUTPUT_ROOT)
            .join("compare")
            .join(format!("{experiment}-{label}"))
    });
    let plan = ComparePlan {
        experiment,
        experiments_dir: cli.experiments_dir.clone(),
        base_set,
        variants,
        seeds: (1..=args.seeds).collect(),
        steps: args.steps,
        out,
        quiet: cli.quiet,
        flat: false,
    };
    let name = format!("{}-{label}", plan.experiment);
    run_study(cli, &plan, &args.executor, &name)
}
