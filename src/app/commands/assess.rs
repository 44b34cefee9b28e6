//! `workbench assess`: policies and the unequipped reference on a large paired encounter
//! set, the field's figures with their intervals, one report.

use std::io::IsTerminal;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use crate::agents::Policy;
use crate::app::assess::rows::RowsWriter;
use crate::app::assess::{AssessDir, figure, report};
use crate::app::cli::*;
use crate::app::interrupt::{install_interrupt_handler, interrupted};
use crate::app::output;
use crate::app::recording::Recorder;
use crate::app::recording::live::LiveView;
use crate::app::run_dir::{self, OUTPUT_ROOT, SHIPPED_ROOT};
use crate::assess::run::{Row, Tally};
use crate::assess::stress::cem::CemSettings;
use crate::assess::stress::study::{StressProgress, StressSettings, stress};
use crate::assess::summary::StressReport;
use crate::assess::{Context, EncounterModel, Settings, fly_encounters, summarize};
use crate::error::{Error, Result, exit};
use crate::experiment::Experiment;
use crate::protocol::Episode;

/// Encounters of an assessment by default: about two minutes here for the shipped
/// `moving_stochastic` policy, `velocity_obstacle` and `straight` (the docs' timing).
pub const DEFAULT_ENCOUNTERS: u64 = 500_000;
/// The most encounters one assessment flies (memory does not grow with the count; time
/// does).
pub const MAX_ENCOUNTERS: u64 = 100_000_000;
/// The unnecessary-manoeuvre threshold by default (m): twice the largest heading change's
/// lateral offset after one 20 m/s step (2 × 20 m · sin 30° = 20 m) is far below it; 100 m
/// is two thirds of the intruders' separation standard, a deliberate departure.
pub const DEFAULT_DEVIATION_M: f64 = 100.0;

/// The policies an assessment flies by default: the shipped one (where the case has one)
/// and `velocity_obstacle`.
fn default_policies(exp: &Experiment) -> Vec<String> {
    let mut v = Vec::new();
    if let Some(d) = run_dir::shipped_policy(Path::new(SHIPPED_ROOT), &exp.scenario.name) {
        v.push(d.path().display().to_string());
    }
    v.push("velocity_obstacle".to_string());
    v
}

pub(crate) fn cmd_assess(cli: &Cli, args: &AssessArgs) -> Result<i32> {
    let exp = load(&cli.experiments_dir, &args.exp)?;
    if exp.scenario.is_multi() {
        return Err(Error::Usage(format!(
            "`{}` lists [[aircraft]]: the assessment flies one ownship's encounters; evaluate a \
             multi-agent scenario with `workbench eval`",
            exp.scenario.name
        )));
    }
    if args.encounters == 0 || args.encounters > MAX_ENCOUNTERS {
        return Err(Error::Usage(format!(
            "--encounters {}: must be within [1, {MAX_ENCOUNTERS}]",
            args.encounters
        )));
    }
    if !(args.deviation_m.is_finite() && args.deviation_m > 0.0 && args.deviation_m <= 1.0e6) {
        return Err(Error::Usage(format!(
            "--deviation-m {}: must be a distance above 0 and at most 1e6 m",
            args.deviation_m
        )));
    }
    let encounters = capped("--encounters", args.encounters)?;
    let model = EncounterModel::of(&exp.scenario).map_err(Error::Usage)?;
    // The policies act in the encounters' world (the same observation layout).
    let mut world = (*exp).clone();
    world.scenario = model.scenario.clone();
    let specs = if args.policies.is_empty() {
        default_policies(&exp)
    } else {
        args.policies.clone()
    };
    let (mut reference, reference_name) = resolve(&args.reference, &world)?;
    let mut policies: Vec<Box<dyn Policy>> = Vec::new();
    let mut names = Vec::new();
    for spec in &specs {
        let (p, _) = resolve(spec, &world)?;
        names.push(p.name());
        policies.push(p);
    }
    // A suite is read and every shifted case validated before anything flies.
    let suite_cases = match &args.suite {
        Some(path) => {
            let suite = crate::assess::suite::read(path)?;
            let cases = crate::assess::suite::cases(
                &suite,
                &path.display().to_string(),
                &exp,
                &|extra: &[String]| {
                    let mut set = args.exp.set.clone();
                    set.extend(extra.iter().cloned());
                    crate::experiment::load(&args.exp.experiment, &cli.experiments_dir, &set)
                },
            )?;
            Some((path.display().to_string(), cases))
        }
        None => None,
    };
    let out_path = match &args.out {
        Some(d) => d.clone(),
        None => output::fresh_dir(
            &Path::new(OUTPUT_ROOT)
                .join(&exp.scenario.name)
                .join("assess"),
        ),
    };
    output::prepare_dir(&out_path)?;
    let _lock = output::FolderLock::acquire(&out_path)?;
    let dir = AssessDir::at(&out_path);
    let mut rows = match args.rows {
        true => {
            let mut flyers = vec![reference_name.clone()];
            flyers.extend(names.iter().cloned());
            Some(RowsWriter::create(&dir.file(AssessDir::ROWS), &flyers)?)
        }
        false => None,
    };
    let settings = Settings {
        encounters,
        threads: exp.run.threads(),
        deviation_m: args.deviation_m,
        rows: args.rows,
    };
    if !cli.quiet {
        eprintln!(
            "assessing {} against {} on {} encounters of `{}` ({} threads): {}",
            names.join(", "),
            reference_name,
            encounters,
            exp.scenario.name,
            settings.threads,
            model.description
        );
    }
    install_interrupt_handler();
    let terminal = std::io::stderr().is_terminal();
    let bar = crate::app::progress::encounters_bar(encounters, cli.quiet || !terminal);
    let started = Instant::now();
    let mut last_line = Instant::now();
    let mut done = 0u64;
    let mut acc: Option<Tally> = None;
    let mut write_error: Option<Error> = None;
    let mut on_chunk = |_: usize, t: &Tally, chunk_rows: &[Row]| {
        done += t.reference.n;
        match &mut acc {
            Some(a) => a.merge(t),
            None => acc = Some(t.clone()),
        }
        if let Some(w) = rows.as_mut()
            && write_error.is_none()
            && let Err(e) = w.write(chunk_rows)
        {
            write_error = Some(e);
        }
        bar.set_position(done);
        if !cli.quiet && !terminal && last_line.elapsed().as_secs_f64() >= 10.0 {
            last_line = Instant::now();
            let a = acc.as_ref().expect("merged");
            let rr: Vec<String> = a
                .policies
                .iter()
                .zip(&names)
                .map(|(p, n)| {
                    let r = p.nmac.ratio();
                    format!(
                        "{n}: risk ratio {}",
                        r.value.map_or("-".into(), |v| format!("{v:.3}"))
                    )
                })
                .collect();
            eprintln!(
                "encounters {done}/{encounters}  {}  {:.0} episodes/s",
                rr.join("  "),
                done as f64 * (1 + names.len()) as f64 / started.elapsed().as_secs_f64()
            );
        }
    };
    let outcome = fly_encounters(
        &model,
        reference.as_mut(),
        &mut policies,
        &settings,
        &mut on_chunk,
        &interrupted,
    );
    bar.finish_and_clear();
    if let Some(e) = write_error {
        return Err(e);
    }
    if let Some(w) = rows {
        w.finish()?;
    }
    let ctx = Context {
        experiment: exp.scenario.name.clone(),
        distribution: model.description.clone(),
        first_seed: model.first_seed,
        reference: reference_name,
        policies: names,
        nmac_m: model.scenario.safety.nmac_m(),
        well_clear_m: model.scenario.safety.well_clear_m(),
        deviation_m: args.deviation_m,
        seconds: started.elapsed().as_secs_f64(),
    };
    let mut assessment = summarize(&ctx, &outcome);
    if args.stress > 0 && outcome.flown == encounters {
        let (report, episodes) =
            stress_test(cli, args, exp.run.threads(), &model, &policies, &ctx)?;
        assessment.stress = Some(report);
        let stressed = Experiment {
            scenario: model.scenario.clone(),
            ..(*exp).clone()
        };
        let mut rec = Recorder::create(
            &dir.file(AssessDir::FAILURES_RRD),
            &stressed,
            false,
            &LiveView::Off,
        )?;
        let eps: Vec<Episode> = episodes.iter().map(|(_, e)| e.clone()).collect();
        rec.log_episodes(&stressed, &eps)?;
        rec.finish()?;
        figure::failures_png(&stressed, &episodes, &dir.file(AssessDir::FAILURES_PNG))?;
    }
    if let Some((file, cases)) = &suite_cases {
        let mut specs_all: Vec<String> = specs.clone();
        specs_all.push(args.reference.clone());
        let episodes = capped("--suite-episodes", args.suite_episodes as u64)? as usize;
        let report = run_suite(cli, &exp, file, cases, &specs_all, episodes)?;
        figure::suite_png(&report, &dir.file(AssessDir::SUITE_PNG))?;
        assessment.suite = Some(report);
    }
    output::write_json(&dir.file(AssessDir::JSON), &assessment)?;
    let png = dir.file(AssessDir::CONVERGENCE_PNG);
    figure::convergence_png(&assessment, &png)?;
    let command = reproduce_command(args, &exp.scenario.name, &out_path);
    let md = report::markdown(&assessment, &command, &dir);
    output::atomic_write(&dir.file(AssessDir::REPORT_MD), md.as_bytes())?;
    let read = |name: &str, wanted: bool| -> Result<Option<Vec<u8>>> {
        let p = dir.file(name);
        match wanted {
            true => std::fs::read(&p).map(Some).map_err(|e| Error::io(&p, e)),
            false => Ok(None),
        }
    };
    let convergence = read(AssessDir::CONVERGENCE_PNG, true)?;
    let failures = read(AssessDir::FAILURES_PNG, assessment.stress.is_some())?;
    let suite = read(AssessDir::SUITE_PNG, assessment.suite.is_some())?;
    let html = report::html(
        &md,
        &format!("assessment: {}", exp.scenario.name),
        &[
            (AssessDir::CONVERGENCE_PNG, convergence.as_deref()),
            (AssessDir::FAILURES_PNG, failures.as_deref()),
            (AssessDir::SUITE_PNG, suite.as_deref()),
        ],
    );
    output::atomic_write(&dir.file(AssessDir::REPORT_HTML), html.as_bytes())?;
    println!("{}", ratio_table(&assessment));
    if !cli.quiet {
        println!(
            "report written to {}",
            dir.file(AssessDir::REPORT_HTML).display()
        );
    }
    if outcome.flown < encounters {
        eprintln!(
            "interrupted: the report covers the first {} of {encounters} encounters",
            outcome.flown
        );
        return Ok(exit::INTERRUPTED);
    }
    Ok(exit::OK)
}

/// `value` of an assessment's budget (`flag`: the encounters, or a per-encounter count of
/// episodes), capped by the encounter cap when it is set (the docs' examples run under it),
/// with a note.
fn capped(flag: &str, value: u64) -> Result<u64> {
    match crate::app::budget::encounters_cap()? {
        Some(cap) if cap < value => {
            eprintln!(
                "note: {} caps {flag} at {cap} of {value}",
                crate::app::budget::ENCOUNTERS_VAR
            );
            Ok(cap)
        }
        _ => Ok(value),
    }
}

/// The stress test of the first policy (and, with --differential, against the second).
fn stress_test(
    cli: &Cli,
    args: &AssessArgs,
    threads: usize,
    model: &EncounterModel,
    policies: &[Box<dyn Policy>],
    ctx: &Context,
) -> Result<(StressReport, Vec<(String, Episode)>)> {
    let settings = StressSettings {
        encounters: args.stress,
        screen: capped("--stress-screen", args.stress_screen.max(1) as u64)? as usize,
        search_episodes: capped("--stress-episodes", args.stress_episodes.max(1) as u64)? as usize,
        monte_carlo: capped("--monte-carlo", args.monte_carlo as u64)? as usize,
        cem: CemSettings::default(),
        subset: crate::assess::stress::subset::SubsetSettings::default(),
        differential: args.differential,
        resets: args.stress_resets,
        threads,
        seed: model.first_seed,
    };
    if args.differential && policies.len() < 2 {
        return Err(Error::Usage(
            "--differential: needs two policies (--policy A --policy B)".into(),
        ));
    }
    if !cli.quiet {
        eprintln!(
            "stress-testing {} on {} encounters it flies clean ({} search episodes, {} Monte \
             Carlo episodes each{})",
            ctx.policies[0],
            args.stress,
            settings.search_episodes,
            settings.monte_carlo,
            if args.differential {
                ", differential"
            } else {
                ""
            }
        );
    }
    let quiet = cli.quiet;
    let total = args.stress;
    let out = stress(model, policies, &ctx.policies, &settings, &|p| {
        if quiet {
            return;
        }
        match p {
            StressProgress::Screened { scanned, chosen } => {
                eprintln!("screened {scanned} encounters: {chosen}/{total} fly clean")
            }
            StressProgress::Stressed(k) => eprintln!("stressed {k}/{total} encounters"),
        }
    })
    .map_err(Error::Usage)?;
    let speedups = out.encounters.iter().filter_map(|e| e.speedup).collect();
    let episodes = out
        .encounters
        .iter()
        .map(|e| {
            e.search_episodes + e.estimate_episodes + e.subset_episodes + e.monte_carlo.episodes
        })
        .sum::<u64>()
        + out.screening_episodes;
    Ok((
        StressReport {
            policy: ctx.policies[0].clone(),
            against: args.differential.then(|| ctx.policies[1].clone()),
            scanned: out.scanned,
            screen: settings.screen as u64,
            screening_episodes: out.screening_episodes,
            resets: settings.resets,
            encounters: out.encounters,
            speedups,
            episodes,
        },
        out.episodes,
    ))
}

/// Every flyer (`specs`, resolved per case) on the test protocol of the experiment
/// unchanged and of each shifted case.
fn run_suite(
    cli: &Cli,
    exp: &Experiment,
    file: &str,
    cases: &[(crate::assess::suite::ShiftedCase, Experiment)],
    specs: &[String],
    episodes: usize,
) -> Result<crate::assess::summary::SuiteReport> {
    use crate::assess::summary::{PairedTest, Rate, SuiteCell, SuiteReport, SuiteRow};
    let fly = |e: &Experiment| -> Result<Vec<SuiteCell>> {
        // The test protocol, or `episodes` seeded episodes of the case's reset distribution.
        let (e, set) = if episodes == 0 {
            (Arc::new(e.clone()), None)
        } else {
            let model = EncounterModel::of_with(&e.scenario, false).map_err(Error::Usage)?;
            let world = Experiment {
                scenario: model.scenario.clone(),
                ..e.clone()
            };
            let set: Vec<crate::protocol::EpisodeSpec> =
                (0..episodes as u64).map(|i| model.spec(i)).collect();
            (Arc::new(world), Some(set))
        };
        let mut first: Option<Vec<bool>> = None;
        let mut cells = Vec::new();
        for spec in specs {
            let (mut p, _) = run_dir::resolve_policy(spec, &e, None)?;
            let summary = match &set {
                None => crate::protocol::evaluate(&e, p.as_mut()).0,
                Some(set) => {
                    crate::protocol::evaluate_episodes(
                        &e,
                        p.as_mut(),
                        set,
                        format!("{episodes} seeded episodes"),
                        &|| false,
                    )
                    .expect("never stopped")
                    .0
                }
            };
            let ok: Vec<bool> = summary.per_episode.iter().map(|m| m.success).collect();
            let vs_first = first.as_ref().map(|f| PairedTest::of(&ok, f));
            cells.push(SuiteCell {
                policy: p.name(),
                success: Rate::of(summary.successes as u64, summary.episodes as u64),
                vs_first,
            });
            first.get_or_insert(ok);
        }
        Ok(cells)
    };
    let mut rows = vec![SuiteRow {
        shift: "unchanged".into(),
        field: String::new(),
        apply: None,
        magnitude: None,
        inside: true,
        overrides: Vec::new(),
        results: fly(exp)?,
    }];
    for (k, (c, e)) in cases.iter().enumerate() {
        if !cli.quiet {
            eprintln!(
                "suite {}/{}: {} {:?} {}",
                k + 1,
                cases.len(),
                c.shift,
                c.apply,
                c.magnitude
            );
        }
        rows.push(SuiteRow {
            shift: c.shift.clone(),
            field: c.field.clone(),
            apply: Some(c.apply),
            magnitude: Some(c.magnitude),
            inside: c.inside,
            overrides: c.overrides.clone(),
            results: fly(e)?,
        });
    }
    Ok(SuiteReport {
        file: file.to_string(),
        cases: cases.len(),
        outside: cases.iter().filter(|(c, _)| !c.inside).count(),
        episodes: match episodes {
            0 => "its own test protocol".into(),
            n => format!("{n} seeded episodes of its reset distribution (no disturbances)"),
        },
        rows,
    })
}

fn resolve(spec: &str, world: &Experiment) -> Result<(Box<dyn Policy>, String)> {
    let (p, _) = run_dir::resolve_policy(spec, world, None)?;
    let name = p.name();
    Ok((p, name))
}

/// The terminal table: one line per policy.
fn ratio_table(a: &crate::assess::Assessment) -> String {
    let mut t = crate::app::table::Markdown::new(&[
        "policy",
        "risk ratio [95 %]",
        "LoWC ratio [95 %]",
        "success",
    ]);
    let show = |r: &crate::assess::stats::Ratio| {
        format!(
            "{} [{:.3}, {}]",
            r.value.map_or("-".into(), |v| format!("{v:.3}")),
            r.lower,
            r.upper.map_or("∞".into(), |u| format!("{u:.3}"))
        )
    };
    t.row(vec![
        format!("{} (reference)", a.reference.name),
        "1".into(),
        "1".into(),
        format!("{:.4}", a.reference.success.value),
    ]);
    for p in &a.policies {
        t.row(vec![
            p.name.clone(),
            show(&p.risk_ratio),
            show(&p.well_clear_ratio),
            format!("{:.4}", p.success.value),
        ]);
    }
    t.render()
}

fn reproduce_command(args: &AssessArgs, experiment: &str, out: &Path) -> String {
    let mut c = format!("workbench assess {experiment}");
    for s in &args.exp.set {
        c.push_str(&format!(" --set '{s}'"));
    }
    for p in &args.policies {
        c.push_str(&format!(" --policy {p}"));
    }
    if args.reference != "straight" {
        c.push_str(&format!(" --reference {}", args.reference));
    }
    c.push_str(&format!(" --encounters {}", args.encounters));
    if args.deviation_m != DEFAULT_DEVIATION_M {
        c.push_str(&format!(" --deviation-m {}", args.deviation_m));
    }
    if args.rows {
        c.push_str(" --rows");
    }
    if let Some(f) = &args.suite {
        c.push_str(&format!(" --suite {}", f.display()));
        if args.suite_episodes > 0 {
            c.push_str(&format!(" --suite-episodes {}", args.suite_episodes));
        }
    }
    if args.stress > 0 {
        c.push_str(&format!(
            " --stress {} --stress-episodes {} --monte-carlo {}",
            args.stress, args.stress_episodes, args.monte_carlo
        ));
        if args.stress_resets {
            c.push_str(" --stress-resets");
        }
        if args.stress_screen > 1 {
            c.push_str(&format!(" --stress-screen {}", args.stress_screen));
        }
        if args.differential {
            c.push_str(" --differential");
        }
    }
    c.push_str(&format!(" --out {}", out.display()));
    c
}
