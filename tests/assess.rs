//! `workbench assess` and the probability model under it: the disturbance draws' density
//! against the flown positions, paired encounters, thread independence, the report's files
//! through the built binary, and bad input.

mod common;

use workbench::agents;
use workbench::assess::run::Settings;
use workbench::assess::{EncounterModel, fly_encounters};
use workbench::protocol::{EpisodeSpec, fly_episode};
use workbench::sim::scenario::ActionMode;
use workbench::sim::{Env, make_env};

/// ln √(2π).
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_7;

/// The ownship's position disturbance, recovered from the flown positions of a straight
/// flight (no clamp, no ring noise), has the log-density the environment reports, and the
/// displacements look like N(0, σ²) draws.
#[test]
fn the_position_disturbance_has_the_reported_log_likelihood() {
    let sigma = 5.0f64;
    let exp = common::exp(
        "moving_stochastic",
        &[
            "disturbance.ownship_position_sd_m=5",
            "safety.conflict_terminates=false",
        ],
    );
    let mut env = make_env(&exp.scenario, 7);
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset(Some(11), &mut obs);
    let mut log_l = 0.0f64;
    let mut z_sq = 0.0f64;
    let mut n = 0usize;
    for _ in 0..200 {
        let before = env.unwrapped().position();
        let v = env.unwrapped().velocity();
        let t = env.step(&[0.0], &mut obs);
        let after = env.unwrapped().position();
        // Straight: heading kept, so the commanded step is v·dt; the rest is the draw.
        for (d, c) in [(after.x - before.x, v.x), (after.y - before.y, v.y)] {
            let z = (d - c) as f64 / sigma;
            log_l += -0.5 * z * z - sigma.ln() - LN_SQRT_2PI;
            z_sq += z * z;
            n += 1;
        }
        let reported = t.info.log_likelihood;
        assert!(
            (reported - log_l).abs() < 1e-3 * (1.0 + log_l.abs()),
            "step {}: reported {reported}, recomputed {log_l}",
            t.info.steps
        );
        if t.done() {
            break;
        }
    }
    assert!(n >= 100, "{n} draws");
    // E z² = 1: within 30 % over ≥ 100 draws.
    let m = z_sq / n as f64;
    assert!((0.7..1.3).contains(&m), "mean z² = {m}");
}

/// Off by default: an experiment without `[disturbance]` reports log-likelihood 0 and its
/// intruders keep their velocities; with heading and speed σ they turn and change speed.
#[test]
fn intruder_disturbances_turn_and_speed_up_only_when_asked() {
    let run = |set: &[&str]| {
        let exp = common::exp("moving_stochastic", set);
        let mut env = make_env(&exp.scenario, 3);
        let mut obs = vec![0.0; env.observation_dim()];
        env.reset(Some(5), &mut obs);
        let v0: Vec<_> = env
            .unwrapped()
            .intruders()
            .iter()
            .map(|i| i.velocity)
            .collect();
        let mut last = 0.0;
        for _ in 0..20 {
            last = env.step(&[0.0], &mut obs).info.log_likelihood;
        }
        let v1: Vec<_> = env
            .unwrapped()
            .intruders()
            .iter()
            .map(|i| i.velocity)
            .collect();
        (v0, v1, last)
    };
    let (v0, v1, l) = run(&[]);
    assert_eq!(v0, v1);
    assert_eq!(l, 0.0);
    let (v0, v1, l) = run(&[
        "disturbance.intruder_heading_sd_deg=2",
        "disturbance.intruder_speed_sd_mps=0.5",
    ]);
    assert!(l != 0.0 && l.is_finite());
    for (a, b) in v0.iter().zip(&v1) {
        let turn = (b.y.atan2(b.x) - a.y.atan2(a.x)).abs().to_degrees();
        let dv = (b.length() - a.length()).abs();
        // 20 steps of σ = 2°: the heading random walk's σ is ~9°; the speed's ~2.2 m/s.
        assert!(turn > 0.0 && turn < 60.0, "turned {turn}°");
        assert!(dv > 0.0 && dv < 12.0, "speed changed by {dv}");
    }
}

fn settings(encounters: u64, threads: usize) -> Settings {
    Settings {
        encounters,
        threads,
        deviation_m: 100.0,
        rows: false,
    }
}

/// The reference against itself: every event paired, the ratio exactly 1, no unnecessary
/// manoeuvre; the same tallies on one and on three threads.
#[test]
fn an_encounter_set_is_paired_and_thread_independent() {
    let exp = common::exp("moving_stochastic", &[]);
    let model = EncounterModel::of(&exp.scenario).unwrap();
    assert!(
        model.description.contains("nominal disturbance"),
        "{}",
        model.description
    );
    let fly = |threads: usize| {
        let mut reference = agents::baseline("straight", &model.scenario, &exp.baselines).unwrap();
        let mut policies = vec![
            agents::baseline("straight", &model.scenario, &exp.baselines).unwrap(),
            agents::baseline("velocity_obstacle", &model.scenario, &exp.baselines).unwrap(),
        ];
        fly_encounters(
            &model,
            reference.as_mut(),
            &mut policies,
            &settings(2_500, threads),
            &mut |_, _, _| {},
            &|| false,
        )
    };
    let one = fly(1);
    assert_eq!(one.flown, 2_500);
    assert_eq!(one.episodes, 3 * 2_500);
    assert_eq!(one.bounds, vec![0, 1000, 2000, 2500]);
    let own = &one.total.policies[0];
    assert_eq!(own.nmac.only_system + own.nmac.only_reference, 0);
    assert!(
        own.nmac.both > 0,
        "straight flights into three intruders collide"
    );
    assert_eq!(own.nmac.ratio().value, Some(1.0));
    assert_eq!(own.unnecessary, 0);
    // The planner avoids most of the reference's NMACs.
    let vo = &one.total.policies[1];
    assert!(vo.nmac.system() * 3 < vo.nmac.reference(), "{vo:?}");
    let three = fly(3);
    assert_eq!(three.total, one.total);
    assert_eq!(three.chunks, one.chunks);
}

/// A one-encounter case gets randomised intruder origins: each encounter's seed gives its
/// own layout, the same every time.
#[test]
fn encounters_are_seeded_episodes_of_the_model() {
    let exp = common::exp("moving_deterministic", &[]);
    let model = EncounterModel::of(&exp.scenario).unwrap();
    assert!(
        model.description.contains("randomised intruder origins"),
        "{}",
        model.description
    );
    // The one fixed encounter is now spread: two seeds give two intruder layouts.
    let layout = |i: u64| {
        let mut env = make_env(&model.scenario, 0);
        let mut p = agents::baseline("straight", &model.scenario, &exp.baselines).unwrap();
        let spec: EpisodeSpec = model.spec(i);
        let mut first = None;
        fly_episode(&mut env, p.as_mut(), &spec, ActionMode::Mean, &mut |e| {
            first.get_or_insert(e.intruders()[0].position);
        });
        first.unwrap()
    };
    assert_ne!(layout(1), layout(2));
    assert_eq!(layout(3), layout(3));
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Through the binary: the report's files, `assessment.json`'s ratios with their intervals,
/// the figure's pixels, a self-contained HTML page, and the rows file read back.
#[test]
fn assess_writes_a_report_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a");
    let o = common::workbench(&[
        "-q",
        "assess",
        "moving_stochastic",
        "--policy",
        "velocity_obstacle",
        "--encounters",
        "3000",
        "--rows",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let a = read_json(&out.join("assessment.json"));
    assert_eq!(a["encounters"], 3000);
    assert_eq!(a["reference"]["name"], "straight");
    let p = &a["policies"][0];
    assert_eq!(p["name"], "velocity_obstacle");
    let rr = &p["risk_ratio"];
    let (v, lo, hi) = (
        rr["value"].as_f64().unwrap(),
        rr["lower"].as_f64().unwrap(),
        rr["upper"].as_f64().unwrap(),
    );
    assert!(lo <= v && v <= hi && hi < 1.0, "{rr}");
    assert!(p["well_clear_ratio"]["upper"].as_f64().is_some());
    assert_eq!(a["convergence"].as_array().unwrap().len(), 3);
    // The figure: 1400 × 560 with the policy's blue line.
    let img = image::open(out.join("convergence.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1400, 560));
    let blue = img.pixels().filter(|p| p.0 == [31, 119, 180]).count();
    assert!(blue > 200, "{blue} pixels of the policy's colour");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| velocity_obstacle |"), "{md}");
    assert!(md.contains(
        "workbench assess moving_stochastic --policy velocity_obstacle --encounters 3000 --rows"
    ));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<table>") && html.contains("src=\"data:image/png;base64,"));
    assert!(!html.contains("src=\"convergence.png\""));
    // Rows: 3,000 encounters × 2 flyers, names in the metadata, readable by arrow's reader.
    let f = std::fs::File::open(out.join("encounters.arrow")).unwrap();
    let reader = arrow_ipc::reader::FileReader::try_new(f, None).unwrap();
    let flyers = reader.schema().metadata()["flyers"].clone();
    assert_eq!(flyers, r#"["straight","velocity_obstacle"]"#);
    let rows: usize = reader.map(|b| b.unwrap().num_rows()).sum();
    assert_eq!(rows, 6000);
    // The NMAC count of the rows is the JSON's.
    let f = std::fs::File::open(out.join("encounters.arrow")).unwrap();
    let mut nmac_vo = 0u64;
    for b in arrow_ipc::reader::FileReader::try_new(f, None).unwrap() {
        let b = b.unwrap();
        let flyer = b.column_by_name("flyer").unwrap();
        let flyer = flyer
            .as_any()
            .downcast_ref::<arrow_array::UInt16Array>()
            .unwrap();
        let nmac = b.column_by_name("nmac").unwrap();
        let nmac = nmac
            .as_any()
            .downcast_ref::<arrow_array::BooleanArray>()
            .unwrap();
        nmac_vo += (0..b.num_rows())
            .filter(|&i| flyer.value(i) == 1 && nmac.value(i))
            .count() as u64;
    }
    assert_eq!(nmac_vo, p["nmac"]["events"].as_u64().unwrap());
}

#[test]
fn bad_assessments_are_refused_before_flying() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let out = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["--encounters", "0"], "--encounters 0"),
        (vec!["--deviation-m", "-3"], "--deviation-m -3"),
        (
            vec!["--policy", "no_such_policy"],
            "unknown policy `no_such_policy`",
        ),
        (vec!["--reference", "nope"], "unknown policy `nope`"),
        (
            vec!["--set", "safety.well_clear_m=100"],
            "safety.well_clear_m",
        ),
        (
            vec!["--set", "disturbance.intruder_heading_sd_deg=-1"],
            "disturbance.intruder_heading_sd_deg",
        ),
        (vec!["--set", "disturbance.wind=3"], "disturbance.wind"),
    ] {
        let mut a = vec!["-q", "assess", "moving_stochastic", "--out", out];
        a.extend(args);
        let o = common::workbench(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {}", common::stderr(&o));
        assert!(
            common::stderr(&o).contains(needle),
            "{a:?}: {}",
            common::stderr(&o)
        );
        assert!(!std::path::Path::new(out).join("assessment.json").exists());
    }
}

/// The stress test through the binary: the failures found, their probability and plain
/// Monte Carlo per encounter, differentially too, and the playback and figure files.
#[test]
fn a_stress_test_finds_failures_and_plays_them_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = common::workbench(&[
        "-q",
        "assess",
        "moving_stochastic",
        "--policy",
        "velocity_obstacle",
        "--policy",
        "straight",
        "--encounters",
        "1000",
        "--stress",
        "2",
        "--stress-episodes",
        "150",
        "--monte-carlo",
        "300",
        "--differential",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let a = read_json(&out.join("assessment.json"));
    let st = &a["stress"];
    assert_eq!(st["policy"], "velocity_obstacle");
    assert_eq!(st["against"], "straight");
    let encounters = st["encounters"].as_array().unwrap();
    assert_eq!(encounters.len(), 2);
    for e in encounters {
        assert_eq!(e["search_episodes"], 150);
        assert_eq!(e["monte_carlo"]["episodes"], 300);
        if let Some(f) = e["most_likely"].as_object() {
            assert!(f["miss_m"].as_f64().unwrap() <= 0.0);
            assert!(f["log_likelihood"].as_f64().unwrap() < 0.0);
        }
        // Straight flies into what the planner avoids: it fails alone somewhere.
        assert!(e["differential_reverse"].is_object(), "{e}");
    }
    let png = image::open(out.join("failures.png")).unwrap().to_rgb8();
    assert!(png.width() > 500);
    let rrd = std::fs::read(out.join("failures.rrd")).unwrap();
    assert!(
        rrd.len() > 1000 && rrd.starts_with(b"RRF"),
        "{} bytes",
        rrd.len()
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Stress test of velocity_obstacle"));
    assert!(md.contains("failures.rrd"));
}

/// A screened stress test over the reset draws through the binary: the screening's
/// episodes are counted, subset simulation runs beside the other searches, the failures
/// found (their starts and headings chosen by the search) fly again from their draws.
#[test]
fn a_screened_stress_test_over_resets_runs_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = common::workbench(&[
        "-q",
        "assess",
        "moving_stochastic",
        "--policy",
        "velocity_obstacle",
        "--encounters",
        "500",
        "--stress",
        "2",
        "--stress-screen",
        "3",
        "--stress-resets",
        "--stress-episodes",
        "100",
        "--monte-carlo",
        "200",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let st = &read_json(&out.join("assessment.json"))["stress"];
    assert_eq!(st["screen"], 3);
    let encounters = st["encounters"].as_array().unwrap();
    assert_eq!(encounters.len(), 2);
    let screened = st["screening_episodes"].as_u64().unwrap();
    assert!(screened >= 6, "{screened}");
    let mut found = 0;
    for e in encounters {
        assert!(e["subset_episodes"].as_u64().unwrap() >= 100, "{e}");
        assert!(!e["subset_levels"].as_array().unwrap().is_empty());
        found += usize::from(e["subset_most_likely"].is_object() || e["most_likely"].is_object());
    }
    assert!(found >= 1, "{st}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("2 plain Monte Carlo episodes"), "{md}");
    assert!(md.contains("subset simulation"));
}

/// Every shipped suite names its case, and every shifted case of it validates (the suites'
/// shifts stay within the fields' limits); most shifts lie outside the paper policies'
/// training distributions.
#[test]
fn every_shipped_suite_validates_against_its_case() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for (name, _) in workbench::experiment::BUILTIN {
        assert!(
            root.join("experiments/suites")
                .join(format!("{name}.toml"))
                .is_file(),
            "{name}: a suite is shipped"
        );
    }
    let mut files: Vec<_> = std::fs::read_dir(root.join("experiments/suites"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 8, "{files:?}");
    for path in files {
        let suite = workbench::assess::suite::read(&path).unwrap();
        let name = suite.experiment.as_str();
        let exp = common::exp(name, &[]);
        let cases = workbench::assess::suite::cases(&suite, name, &exp, &|set: &[String]| {
            workbench::experiment::load(name, &root.join("experiments"), set)
        })
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(cases.len() >= 6, "{name}: {} cases", cases.len());
        let outside = cases.iter().filter(|(c, _)| !c.inside).count();
        assert!(2 * outside >= cases.len(), "{name}");
        for (c, e) in &cases {
            assert_ne!(
                e.scenario, exp.scenario,
                "{name}: {} {} changes nothing",
                c.shift, c.magnitude
            );
        }
    }
}

/// A suite's bad input is refused before anything flies, naming the suite's shift and field.
#[test]
fn bad_suites_are_refused_naming_the_shift() {
    let dir = tempfile::tempdir().unwrap();
    let write = |body: &str| {
        let p = dir.path().join("suite.toml");
        std::fs::write(&p, format!("experiment = \"moving_stochastic\"\n{body}")).unwrap();
        p
    };
    let out = dir.path().join("o");
    for (body, needle) in [
        (
            "[[shift]]\nname = \"x\"\nfield = \"intruders.no_such\"\napply = \"set\"\nmagnitudes = [1.0]\n",
            "shift[0].field",
        ),
        (
            "[[shift]]\nname = \"x\"\nfield = \"goal.radius_m\"\napply = \"scale\"\nmagnitudes = [0.0]\n",
            "shift[0].magnitudes",
        ),
        (
            "[[shift]]\nname = \"fast\"\nfield = \"intruders.speed_mps\"\napply = \"set\"\nmagnitudes = [20000.0]\n",
            "intruders[0].speed_mps",
        ),
        (
            "[[shift]]\nname = \"x\"\nfield = \"goal.radius_m\"\napply = \"widen\"\nmagnitudes = [1.0]\n",
            "not a range",
        ),
        (
            "[[shift]]\nname = \"x\"\nfield = \"goal.radius_m\"\napply = \"scale\"\nmagnitudes = [0.5]\ninside = [true, false]\n",
            "shift[0].inside",
        ),
        (
            "[[shift]]\nname = \"x\"\nfield = \"goal.radius_m\"\napply = \"stretch\"\nmagnitudes = [0.5]\n",
            "stretch",
        ),
    ] {
        let p = write(body);
        let o = common::workbench(&[
            "-q",
            "assess",
            "moving_stochastic",
            "--suite",
            p.to_str().unwrap(),
            "--encounters",
            "10",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{body}: {}", common::stderr(&o));
        assert!(
            common::stderr(&o).contains(needle),
            "{body}: {}",
            common::stderr(&o)
        );
        assert!(!out.join("assessment.json").exists());
    }
}

/// A suite through the binary: the unchanged case first, each shift at each magnitude, a
/// paired test against the first policy, the figure.
#[test]
fn a_suite_runs_every_shift_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = common::workbench(&[
        "-q",
        "assess",
        "static_circle",
        "--policy",
        "velocity_obstacle",
        "--encounters",
        "500",
        "--suite",
        "experiments/suites/static_circle.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let a = read_json(&out.join("assessment.json"));
    let rows = a["suite"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1 + 8);
    assert_eq!(rows[0]["shift"], "unchanged");
    // The planner keeps the paper's 160 / 160 unchanged (the results page).
    assert_eq!(rows[0]["results"][0]["success"]["events"], 160);
    for r in rows {
        let cells = r["results"].as_array().unwrap();
        assert_eq!(cells.len(), 2, "velocity_obstacle and the reference");
        assert!(cells[0]["vs_first"].is_null());
        assert!(cells[1]["vs_first"]["p_worse"].as_f64().is_some());
    }
    let img = image::open(out.join("suite.png")).unwrap().to_rgb8();
    assert_eq!(img.width(), 3 * 460);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("## Robustness suite")
            && md.contains("| obstacle size | scale 1.3 | outside |"),
        "{md}"
    );
}

/// A constant wind moves every aircraft by wind·dt per step on top of its own motion.
#[test]
fn the_wind_drifts_the_ownship_and_the_intruders() {
    let exp = common::exp("moving_stochastic", &["dynamics.wind_mps=[3.0, -2.0]"]);
    let calm = common::exp("moving_stochastic", &[]);
    let run = |e: &workbench::experiment::Experiment| {
        let mut env = make_env(&e.scenario, 1);
        let mut obs = vec![0.0; env.observation_dim()];
        env.reset(Some(9), &mut obs);
        for _ in 0..10 {
            env.step(&[0.0], &mut obs);
        }
        let u = env.unwrapped();
        (u.position(), u.intruders()[0].position)
    };
    let ((p, q), (p0, q0)) = (run(&exp), run(&calm));
    for (a, b) in [(p, p0), (q, q0)] {
        assert!(
            (a.x - b.x - 30.0).abs() < 1e-2 && (a.y - b.y + 20.0).abs() < 1e-2,
            "{a:?} {b:?}"
        );
    }
}

/// On a real encounter where plain Monte Carlo sees failures, the cross-entropy
/// importance-sampling estimate agrees with it: within a factor of two, and the two
/// intervals overlap.
#[test]
fn the_importance_sampling_estimate_agrees_with_plain_monte_carlo_on_an_encounter() {
    use rand::SeedableRng;
    use workbench::assess::stress::cem::{CemSettings, estimate};
    use workbench::assess::stress::uas::UasSim;
    use workbench::assess::stress::{Simulator, rollout};
    let exp = common::exp("moving_stochastic", &[]);
    let model = EncounterModel::of(&exp.scenario).unwrap();
    let mut vo = agents::baseline("velocity_obstacle", &model.scenario, &exp.baselines).unwrap();
    let mc = |sim: &mut UasSim<'_>, n: usize, seed: u64| {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        (0..n)
            .filter(|_| {
                let s = sim.start(&[]);
                rollout(sim, s, &mut rng, usize::MAX).2 <= 0.0
            })
            .count()
    };
    // The first encounter the planner fails on 2–20 % of the time.
    let spec = (0..60u64)
        .map(|i| model.spec(i))
        .find(|spec| {
            let mut sim = UasSim::new(model.scenario.clone(), vo.as_mut(), *spec);
            (10..=100).contains(&mc(&mut sim, 500, 1))
        })
        .expect("an encounter with occasional failures");
    let mut sim = UasSim::new(model.scenario.clone(), vo.as_mut(), spec);
    let n = 4000;
    let k = mc(&mut sim, n, 2);
    let [lo, hi] = workbench::protocol::wilson_interval(k, n);
    let p_mc = k as f64 / n as f64;
    let e = estimate(
        &mut sim,
        &CemSettings {
            per_iteration: 300,
            final_samples: 1500,
            seed: 3,
            ..CemSettings::default()
        },
    );
    let shown = format!("{} [{}, {:?}]", e.probability, e.lower, e.upper);
    assert!(
        e.probability > p_mc / 2.0 && e.probability < p_mc * 2.0,
        "cross-entropy {shown}, Monte Carlo {k} / {n}"
    );
    assert!(
        e.lower <= hi && e.upper.unwrap() >= lo,
        "{shown} vs [{lo}, {hi}]"
    );
    assert!(
        e.effective_failures > 3.0,
        "effective failures {}",
        e.effective_failures
    );
    // Subset simulation on the same encounter: within a factor of three, intervals overlap.
    let sub = workbench::assess::stress::subset::estimate(
        &mut sim,
        &workbench::assess::stress::subset::SubsetSettings {
            per_level: 500,
            seed: 4,
            ..Default::default()
        },
    );
    let shown = format!("{} [{}, {:?}]", sub.probability, sub.lower, sub.upper);
    assert!(
        sub.probability > p_mc / 3.0 && sub.probability < p_mc * 3.0,
        "subset {shown}, Monte Carlo {k} / {n}"
    );
    assert!(
        sub.lower <= hi && sub.upper.unwrap() >= lo,
        "{shown} vs [{lo}, {hi}]"
    );
}

/// With the reset draws searched too, an encounter of `moving_stochastic` keeps only its
/// intruders' origins: plain Monte Carlo over the start box and the headings, the
/// cross-entropy and subset estimates over them agree, and a reset chosen by the search
/// flies exactly as the environment flies that start and those headings.
#[test]
fn stress_searches_over_reset_draws_agree_with_monte_carlo() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    use workbench::assess::stress::cem::{CemSettings, estimate};
    use workbench::assess::stress::uas::{ResetDraws, UasSim};
    use workbench::assess::stress::{Simulator, rollout};
    let exp = common::exp("moving_stochastic", &[]);
    let model = EncounterModel::of(&exp.scenario).unwrap();
    let mut vo = agents::baseline("velocity_obstacle", &model.scenario, &exp.baselines).unwrap();
    let spec = model.spec(0);
    let r = ResetDraws::of(&model.scenario, &spec).unwrap();
    assert_eq!(r.len(), 2 + 3, "the start's x and y, three headings");
    // A reset from draws: z = 0 is the middle of every range.
    let mut env = workbench::sim::make_env(&model.scenario, spec.seed);
    let start = r.apply(&[0.0; 5], &mut env).unwrap();
    assert_eq!(start, [1050.0, 125.0]);
    let mut obs = vec![0.0; workbench::sim::Env::observation_dim(&env)];
    workbench::sim::Env::reset(&mut env, Some(spec.seed), &mut obs);
    let headings: Vec<f64> = env
        .unwrapped()
        .intruders()
        .iter()
        .map(|i| {
            (i.velocity.y as f64)
                .atan2(i.velocity.x as f64)
                .to_degrees()
        })
        .collect();
    for (h, want) in headings.iter().zip([-45.0, 45.0, -135.0]) {
        assert!((h - want).abs() < 1e-3, "{headings:?}");
    }
    let mut sim = UasSim::new(model.scenario.clone(), vo.as_mut(), spec).searching_resets(true);
    assert_eq!(sim.reset_draws(), 5);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
    let n = 3000;
    let k = (0..n)
        .filter(|_| {
            let z: Vec<f64> = (0..5).map(|_| StandardNormal.sample(&mut rng)).collect();
            let s = sim.start(&z);
            rollout(&mut sim, s, &mut rng, usize::MAX).2 <= 0.0
        })
        .count();
    let [lo, hi] = workbench::protocol::wilson_interval(k, n);
    let p_mc = k as f64 / n as f64;
    assert!(
        k > 20,
        "the planner fails somewhere over the resets: {k} / {n}"
    );
    let e = estimate(
        &mut sim,
        &CemSettings {
            per_iteration: 300,
            final_samples: 1500,
            seed: 3,
            ..CemSettings::default()
        },
    );
    assert!(
        e.probability > p_mc / 2.0 && e.probability < p_mc * 2.0 && e.lower <= hi,
        "cross-entropy {} [{}, {:?}], Monte Carlo {k} / {n}",
        e.probability,
        e.lower,
        e.upper
    );
    let f = e.most_likely.expect("a failure");
    assert_eq!(f.reset.len(), 5);
    let sub = workbench::assess::stress::subset::estimate(
        &mut sim,
        &workbench::assess::stress::subset::SubsetSettings {
            per_level: 500,
            seed: 4,
            ..Default::default()
        },
    );
    assert!(
        sub.probability > p_mc / 3.0 && sub.probability < p_mc * 3.0 && sub.lower <= hi,
        "subset {} [{}, {:?}], Monte Carlo {k} / {n} [{lo}, {hi}]",
        sub.probability,
        sub.lower,
        sub.upper
    );
}

/// "More intruders": a suite sets the intruder count a file leaves out; the shifted cases
/// fly four and five intruders in the paper's three-slot observation, and a count that is
/// not whole is refused naming the shift.
#[test]
fn a_suite_sets_the_intruder_count() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let exp = common::exp("moving_stochastic", &[]);
    let load = |set: &[String]| {
        workbench::experiment::load("moving_stochastic", &root.join("experiments"), set)
    };
    let suite = |magnitudes: &str| -> workbench::assess::suite::SuiteFile {
        toml::from_str(&format!(
            "experiment = \"moving_stochastic\"\n[[shift]]\nname = \"more intruders\"\n\
             field = \"spawn.intruder_count\"\napply = \"set\"\nmagnitudes = {magnitudes}\n"
        ))
        .unwrap()
    };
    let cases =
        workbench::assess::suite::cases(&suite("[4.0, 5.0]"), "s.toml", &exp, &load).unwrap();
    for ((_, e), n) in cases.iter().zip([4, 5]) {
        assert_eq!(e.scenario.intruder_count(), n);
        assert_eq!(e.scenario.observation_dim(), exp.scenario.observation_dim());
        let mut env = workbench::sim::make_env(&e.scenario, 1);
        let mut obs = vec![0.0; workbench::sim::Env::observation_dim(&env)];
        workbench::sim::Env::reset(&mut env, Some(1), &mut obs);
        assert_eq!(env.unwrapped().intruders().len(), n);
    }
    let e = workbench::assess::suite::cases(&suite("[3.5]"), "s.toml", &exp, &load).unwrap_err();
    assert!(e.to_string().contains("not a whole number"), "{e}");
}
