//! The assessment's page: Markdown written from `assessment.json`'s figures, and the same
//! page as one self-contained HTML file (pulldown-cmark's rendering, the figure inlined).

use std::fmt::Write as _;

use base64::Engine as _;

use crate::app::assess::AssessDir;
use crate::app::table::Markdown;
use crate::assess::Assessment;
use crate::assess::stats::Ratio;
use crate::assess::summary::Rate;

fn ratio(r: &Ratio) -> String {
    let v = r
        .value
        .map_or("undefined".to_string(), |v| format!("{v:.3}"));
    let up = r.upper.map_or("∞".to_string(), |u| format!("{u:.3}"));
    format!("{v} [{:.3}, {up}]", r.lower)
}

fn p_value(p: f64) -> String {
    if p >= 1e-3 {
        format!("{p:.3}")
    } else {
        format!("{p:.1e}")
    }
}

fn rate(r: &Rate) -> String {
    format!(
        "{:.4} [{:.4}, {:.4}] ({} / {})",
        r.value, r.lower, r.upper, r.events, r.of
    )
}

/// Whether a ratio meets an upper target: shown (its interval lies below), not shown
/// (the estimate does, the interval does not), or missed (the estimate lies above).
fn verdict(r: &Ratio, at_most: f64) -> &'static str {
    match (r.value, r.upper) {
        (_, Some(u)) if u <= at_most => "met (interval below)",
        (Some(v), _) if v <= at_most => "not shown (estimate below, interval reaches above)",
        (Some(_), _) => "missed (estimate above)",
        (None, _) => "undefined (the reference had no event)",
    }
}

/// The page in Markdown; `command` is the command line that reproduces it.
pub fn markdown(a: &Assessment, command: &str, dir: &AssessDir) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Safety assessment: `{}`\n", a.experiment);
    let _ = writeln!(
        s,
        "{} paired encounters ({} episodes) in {:.1} s. Every policy and the unequipped \
         reference (`{}`) flew the same encounters: {}.\n",
        a.encounters, a.episodes, a.seconds, a.reference.name, a.distribution
    );
    let _ = writeln!(
        s,
        "A near-mid-air collision (NMAC) is a closest approach to any hazard within {} m, a \
         loss of well clear (LoWC) one within {} m; an unnecessary manoeuvre is a path that \
         departs by more than {} m from the reference's (at the same step) on an encounter \
         the reference flew without losing well clear.\n",
        a.nmac_m, a.well_clear_m, a.deviation_m
    );
    let _ = writeln!(s, "## Ratios against `{}`\n", a.reference.name);
    let mut t = Markdown::new(&[
        "policy".to_string(),
        "risk ratio (NMAC) [95 %]".to_string(),
        format!("vs ≤ {}", a.targets[0].at_most),
        "LoWC ratio [95 %]".to_string(),
        format!("vs ≤ {}", a.targets[1].at_most),
    ]);
    for p in &a.policies {
        t.row(vec![
            p.name.clone(),
            ratio(&p.risk_ratio),
            verdict(&p.risk_ratio, a.targets[0].at_most).to_string(),
            ratio(&p.well_clear_ratio),
            verdict(&p.well_clear_ratio, a.targets[1].at_most).to_string(),
        ]);
    }
    s.push_str(&t.render());
    let _ = writeln!(
        s,
        "\nTargets: risk ratio ≤ {} and LoWC ratio ≤ {} — {}.\n",
        a.targets[0].at_most, a.targets[1].at_most, a.targets[0].source
    );
    let _ = writeln!(s, "## Rates\n");
    let mut t = Markdown::new(&[
        "flyer",
        "success",
        "NMAC",
        "LoWC",
        "conflict episode",
        "induced NMAC",
        "induced conflict",
        "unnecessary manoeuvre",
        "path / reference's",
        "extra time",
    ]);
    let r = &a.reference;
    t.row(vec![
        format!("{} (reference)", r.name),
        rate(&r.success),
        rate(&r.nmac),
        rate(&r.lowc),
        rate(&r.conflict),
    ]);
    for p in &a.policies {
        t.row(vec![
            p.name.clone(),
            rate(&p.success),
            rate(&p.nmac),
            rate(&p.lowc),
            rate(&p.conflict),
            rate(&p.induced_nmac),
            rate(&p.induced_conflict),
            rate(&p.unnecessary_manoeuvre),
            p.path_ratio.map_or("-".into(), |v| format!("{v:.3}")),
            p.extra_time_s.map_or("-".into(), |v| format!("{v:+.1} s")),
        ]);
    }
    s.push_str(&t.render());
    if !a.comparisons.is_empty() {
        let _ = writeln!(s, "\n## Paired tests between policies\n");
        let mut t = Markdown::new(&[
            "A",
            "B",
            "A fails alone",
            "B fails alone",
            "p (A fails less than B)",
            "p (B fails less than A)",
        ]);
        // One row per pair: the comparisons come in ordered pairs (A, B) and (B, A).
        for c in &a.comparisons {
            let Some(back) = a
                .comparisons
                .iter()
                .find(|d| d.better == c.than && d.than == c.better)
            else {
                continue;
            };
            if a.policies.iter().position(|p| p.name == c.better)
                > a.policies.iter().position(|p| p.name == c.than)
            {
                continue;
            }
            t.row(vec![
                c.better.clone(),
                c.than.clone(),
                c.better_fails_alone.to_string(),
                c.than_fails_alone.to_string(),
                p_value(c.p_value),
                p_value(back.p_value),
            ]);
        }
        s.push_str(&t.render());
    }
    if let Some(st) = &a.stress {
        stress_section(&mut s, st, dir);
    }
    if let Some(su) = &a.suite {
        suite_section(&mut s, su);
    }
    let _ = writeln!(s, "\n## Convergence\n");
    let _ = writeln!(
        s,
        "![the ratios as the encounters accumulate]({})\n",
        AssessDir::CONVERGENCE_PNG
    );
    let _ = writeln!(s, "## Method\n");
    let _ = writeln!(s, "Intervals: {}.\n", a.intervals);
    let _ = writeln!(
        s,
        "Encounter i has the seed {} + i; the numbers are in `{}`.\n",
        a.first_seed,
        AssessDir::JSON
    );
    let _ = writeln!(s, "Reproduce:\n\n```sh\n{command}\n```");
    s
}

fn found(f: &Option<crate::assess::stress::study::FoundFailure>) -> String {
    match f {
        Some(f) => format!(
            "log-likelihood {:.1}, miss {:.1} m, {} steps (episode {})",
            f.log_likelihood, f.miss_m, f.steps, f.found_after
        ),
        None => "none found".into(),
    }
}

fn stress_section(s: &mut String, st: &crate::assess::summary::StressReport, dir: &AssessDir) {
    let _ = writeln!(s, "\n## Stress test of {}\n", st.policy);
    let _ = writeln!(
        s,
        "The first {} encounters that {} flies without an NMAC in {} \
         ({} scanned), each searched over {} for its most likely failure by a Monte-Carlo \
         tree search (adaptive stress testing), the cross-entropy method and subset \
         simulation, the last two with an estimate of the failure probability, and flown by \
         plain Monte Carlo beside them. {} episodes in all, every search rollout counted.\n",
        st.encounters.len(),
        st.policy,
        if st.screen > 1 {
            format!(
                "its flight in the assessment and {} plain Monte Carlo episodes",
                st.screen - 1
            )
        } else {
            "its flight in the assessment (the model's own draws)".into()
        },
        st.scanned,
        if st.resets {
            "its reset draws (the start where drawn from a box, the intruders' headings; \
             the origins stay the encounter's) and the per-step disturbance draws"
        } else {
            "the per-step disturbance draws"
        },
        st.episodes
    );
    if st.encounters.is_empty() {
        let _ = writeln!(
            s,
            "None of the {} encounters scanned flew clean through the screening: failures \
             are not rare enough for a search to earn its keep (a smaller `--stress-screen` \
             takes encounters where they are more frequent).\n",
            st.scanned
        );
        return;
    }
    let mut t = Markdown::new(&[
        "encounter",
        "most likely failure (tree search)",
        "tree search: failing / episodes (first at)",
        "P(failure) [95 %] (cross-entropy: episodes, first failure at, effective failures)",
        "P(failure) [95 %] (subset simulation: episodes, first failure at, levels)",
        "plain Monte Carlo: failures / episodes (first at)",
        "Monte Carlo episodes per failure ÷ the fastest search's first",
    ]);
    let first = |v: Option<u64>| v.map_or("-".into(), |v| v.to_string());
    for e in &st.encounters {
        let p = format!(
            "{:.2e} [{:.2e}, {}] ({}, {}, {:.1})",
            e.probability,
            e.probability_lower,
            e.probability_upper
                .map_or("-".into(), |u| format!("{u:.2e}")),
            e.estimate_episodes,
            first(e.estimate_first_failure_at),
            e.effective_failures
        );
        let sub = format!(
            "{:.2e} [{:.2e}, {}] ({}, {}, {})",
            e.subset_probability,
            e.subset_lower,
            e.subset_upper.map_or("-".into(), |u| format!("{u:.2e}")),
            e.subset_episodes,
            first(e.subset_first_failure_at),
            e.subset_levels.len()
        );
        let mc = &e.monte_carlo;
        t.row(vec![
            e.encounter.to_string(),
            found(&e.most_likely),
            format!(
                "{} / {} ({})",
                e.search_failures,
                e.search_episodes,
                first(e.search_first_failure_at)
            ),
            p,
            sub,
            format!(
                "{} / {} ({})",
                mc.failures,
                mc.episodes,
                first(mc.first_failure_at)
            ),
            e.speedup.map_or("-".into(), |v| {
                format!("{}{v:.1}×", if e.speedup_bound { "≥ " } else { "" })
            }),
        ]);
    }
    s.push_str(&t.render());
    if !st.speedups.is_empty() {
        let mut v = st.speedups.clone();
        v.sort_by(f64::total_cmp);
        let _ = writeln!(
            s,
            "\nSpeedup over plain Monte Carlo (its episodes per failure — its own count where it \
             saw one, else at least a third of its episodes (the rule of three) — over the \
             fastest search's episodes to its first failure): median {:.1}×, range \
             {:.1}×–{:.1}× over {} encounters{}.\n",
            v[v.len() / 2],
            v[0],
            v[v.len() - 1],
            v.len(),
            match st.encounters.iter().filter(|e| e.speedup_bound).count() {
                0 => String::new(),
                n => format!(" ({n} of them lower bounds: Monte Carlo saw no failure)"),
            }
        );
    }
    if let Some(b) = &st.against {
        let _ = writeln!(s, "\n### Differential: {} against {}\n", st.policy, b);
        let mut t = Markdown::new(&[
            "encounter".to_string(),
            format!("{} fails, {} clean", st.policy, b),
            format!("{} fails, {} clean", b, st.policy),
        ]);
        for e in &st.encounters {
            t.row(vec![
                e.encounter.to_string(),
                found(&e.differential),
                found(&e.differential_reverse),
            ]);
        }
        s.push_str(&t.render());
    }
    let _ = writeln!(
        s,
        "\n![the failures found]({})\n\nPlay every failure back step by step:\n\n```sh\nrerun {}\n```\n",
        AssessDir::FAILURES_PNG,
        dir.file(AssessDir::FAILURES_RRD).display()
    );
}

fn suite_section(s: &mut String, su: &crate::assess::summary::SuiteReport) {
    let _ = writeln!(
        s,
        "\n## Robustness suite\n\n`{}`: {} shifted cases ({} outside every training \
         distribution), each flown on {} by every policy (the same episodes: paired). Each cell: successes / episodes [Wilson 95 %]; against the first \
         policy, McNemar's one-sided p-values of fewer (↑) and more (↓) failures.\n",
        su.file, su.cases, su.outside, su.episodes
    );
    let mut header = vec!["shift".to_string(), "magnitude".into(), "training".into()];
    header.extend(su.rows[0].results.iter().map(|c| c.policy.clone()));
    let mut t = Markdown::new(&header);
    for r in &su.rows {
        let mut row = vec![
            r.shift.clone(),
            r.magnitude.map_or("-".into(), |m| {
                format!("{:?} {m}", r.apply.expect("a shift has its apply")).to_lowercase()
            }),
            if r.magnitude.is_none() {
                "-".into()
            } else if r.inside {
                "inside".into()
            } else {
                "outside".into()
            },
        ];
        for c in &r.results {
            let base = format!(
                "{} / {} [{:.3}, {:.3}]",
                c.success.events, c.success.of, c.success.lower, c.success.upper
            );
            row.push(match &c.vs_first {
                Some(p) => format!("{base} ↑{} ↓{}", p_value(p.p_better), p_value(p.p_worse)),
                None => base,
            });
        }
        t.row(row);
    }
    s.push_str(&t.render());
    let _ = writeln!(
        s,
        "\n![success against each shift]({})\n",
        AssessDir::SUITE_PNG
    );
}

/// The page as one HTML file: the Markdown rendered (tables on), the figures inlined as
/// data URLs so the file stands alone (`images`: file name and bytes).
pub fn html(markdown: &str, title: &str, images: &[(&str, Option<&[u8]>)]) -> String {
    use pulldown_cmark::{Options, Parser, html::push_html};
    let mut body = String::new();
    push_html(&mut body, Parser::new_ext(markdown, Options::ENABLE_TABLES));
    for (name, png) in images {
        if let Some(png) = png {
            let data = base64::engine::general_purpose::STANDARD.encode(png);
            body = body.replace(
                &format!("src=\"{name}\""),
                &format!("src=\"data:image/png;base64,{data}\""),
            );
        }
    }
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>\n\
         body {{ font-family: sans-serif; max-width: 1500px; margin: 2em auto; padding: 0 1em; line-height: 1.4; }}\n\
         table {{ border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }}\n\
         th, td {{ border: 1px solid #bbb; padding: 0.3em 0.6em; text-align: left; }}\n\
         th {{ background: #eee; }}\n img {{ max-width: 100%; }}\n\
         pre {{ background: #f4f4f4; padding: 0.6em; overflow-x: auto; }}\n</style>\n</head>\n<body>\n{}</body>\n</html>\n",
        html_escape(title),
        body
    )
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
