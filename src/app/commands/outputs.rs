//! `workbench list`, `figures`, `results` and `export`: what the shipped and given runs show.

use std::path::PathBuf;
use std::sync::Arc;

use crate::app::cli::*;
use crate::app::run_dir::SHIPPED_ROOT;
use crate::app::{figures, results};
use crate::error::exit;
use crate::error::{Error, Result};
use crate::experiment::{self};

pub(crate) fn cmd_list(cli: &Cli) -> Result<i32> {
    for (name, summary) in experiment::list(&cli.experiments_dir) {
        match summary {
            Ok(s) => println!("{name:<30} {s}"),
            Err(e) => println!("{name:<30} (invalid: {e})"),
        }
    }
    Ok(exit::OK)
}

pub(crate) fn cmd_figures(cli: &Cli, args: &FiguresArgs) -> Result<i32> {
    let roots = if args.runs.is_empty() {
        let shipped = PathBuf::from(SHIPPED_ROOT);
        if shipped.is_dir() {
            vec![shipped]
        } else {
            Vec::new()
        }
    } else {
        args.runs.clone()
    };
    let t0 = std::time::Instant::now();
    let cases = figures::discover(&roots)?;
    let report = figures::generate(
        &cases,
        &cli.experiments_dir,
        args.experiment.as_deref(),
        &args.out,
    )?;
    if !cli.quiet {
        for p in &report.written {
            println!("wrote {}", p.display());
        }
        println!(
            "{} files in {:.1} s",
            report.written.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    if report.skipped.is_empty() {
        return Ok(exit::OK);
    }
    for (fig, why) in &report.skipped {
        eprintln!("not drawn: {fig}: {why}");
    }
    Err(Error::Runtime(format!(
        "{} figures lack data; pass --runs with run directories of those experiments",
        report.skipped.len()
    )))
}

pub(crate) fn cmd_results(cli: &Cli, args: &ResultsArgs) -> Result<i32> {
    let builtin: Vec<String> = experiment::BUILTIN
        .iter()
        .map(|(n, _)| n.to_string())
        .collect();
    // (files, experiments) to write: named ones, or the paper cases' pages and the robust one.
    let jobs: Vec<(Vec<std::path::PathBuf>, Vec<String>)> =
        match (&args.update, args.experiments.is_empty()) {
            (Some(f), true) if f.is_empty() => vec![
                (
                    results::DEFAULT_FILES.iter().map(Into::into).collect(),
                    builtin,
                ),
                (
                    vec![results::ROBUST_PAGE.into()],
                    results::ROBUST_EXPERIMENTS
                        .iter()
                        .map(|n| n.to_string())
                        .collect(),
                ),
                (
                    vec![results::MULTI_PAGE.into()],
                    results::MULTI_EXPERIMENTS
                        .iter()
                        .map(|(n, _)| n.to_string())
                        .collect(),
                ),
            ],
            (Some(f), _) if f.is_empty() => vec![(
                results::DEFAULT_FILES.iter().map(Into::into).collect(),
                args.experiments.clone(),
            )],
            (f, all) => vec![(
                f.clone().unwrap_or_default(),
                if all {
                    builtin
                } else {
                    args.experiments.clone()
                },
            )],
        };
    // Every file and experiment checked before any table is computed.
    let mut loaded = Vec::new();
    for (files, names) in jobs {
        let exps = names
            .iter()
            .map(|n| experiment::load(n, &cli.experiments_dir, &[]).map(Arc::new))
            .collect::<Result<Vec<_>>>()?;
        let mut texts = Vec::new();
        for f in &files {
            texts.push(marked_text(f)?);
        }
        loaded.push((files, texts, exps));
    }
    for (files, texts, exps) in loaded {
        let tables = results::markdown(&exps, &args.root)?;
        if files.is_empty() {
            print!("{}", tables.full);
        }
        for (f, text) in files.iter().zip(texts) {
            let new = results::update(&text, &tables).expect("markers checked");
            crate::app::output::atomic_write(f, new.as_bytes())?;
            if !cli.quiet {
                println!("results written into {}", f.display());
            }
        }
    }
    Ok(exit::OK)
}

/// A file `workbench results --update` may rewrite: its text, which has a pair of markers.
fn marked_text(f: &std::path::Path) -> Result<String> {
    let empty = results::Tables {
        full: String::new(),
        summary: String::new(),
        algorithms: String::new(),
        multi: String::new(),
    };
    let text = std::fs::read_to_string(f).map_err(|e| Error::io(f, e))?;
    if results::update(&text, &empty).is_none() {
        return Err(Error::Usage(format!(
            "{} lacks the results markers (`{}` … `{}`, `{}` … `{}`, `{}` … `{}`, or `{}` … `{}`)",
            f.display(),
            results::MARKERS[0],
            results::MARKERS[1],
            results::SUMMARY_MARKERS[0],
            results::SUMMARY_MARKERS[1],
            results::ALGORITHM_MARKERS[0],
            results::ALGORITHM_MARKERS[1],
            results::MULTI_MARKERS[0],
            results::MULTI_MARKERS[1]
        )));
    }
    Ok(text)
}

pub(crate) fn cmd_export(cli: &Cli, args: &ExportArgs) -> Result<i32> {
    let written = crate::app::export::export(&args.run, &args.out)?;
    if !cli.quiet {
        println!(
            "wrote {} ({} tensors) and {}",
            written.weights.display(),
            written.tensors,
            written.description.display()
        );
    }
    Ok(exit::OK)
}

pub(crate) fn cmd_reference(cli: &Cli, args: &ReferenceArgs) -> Result<i32> {
    let pages = crate::app::reference::run(&args.out, args.check)?;
    if !cli.quiet {
        let what = if args.check { "current" } else { "written" };
        println!("{} in {}: {what}", pages.join(", "), args.out.display());
    }
    Ok(exit::OK)
}
