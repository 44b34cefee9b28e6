//! Recordings are decoded with rerun's own decoder: entity paths, timelines, row counts and
//! static-ness must be what the run or evaluation logged.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use rerun::StoreKind;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use workbench::agents::baseline;
use workbench::agents::log::{CORE, CoreMetrics, LogRow, Plot};
use workbench::agents::ppo::log::{METRICS, PpoMetrics};
use workbench::app::recording::Recorder;
use workbench::protocol::evaluate;

#[derive(Debug, Default)]
struct Entity {
    static_rows: usize,
    temporal_rows: usize,
    timelines: std::collections::BTreeSet<String>,
}

fn decode(path: &Path) -> BTreeMap<String, Entity> {
    decode_store(path, StoreKind::Recording)
}

fn decode_store(path: &Path, kind: StoreKind) -> BTreeMap<String, Entity> {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut out: BTreeMap<String, Entity> = BTreeMap::new();
    for msg in DecoderApp::decode_eager(file).expect("valid rrd") {
        if let LogMsg::ArrowMsg(store, arrow) = msg.expect("message decodes")
            && store.kind() == kind
        {
            let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
            let e = out.entry(chunk.entity_path().to_string()).or_default();
            if chunk.is_static() {
                e.static_rows += chunk.num_rows();
            } else {
                e.temporal_rows += chunk.num_rows();
                // `log_time` is the SDK's own wall-clock timeline, added to every row.
                e.timelines.extend(
                    chunk
                        .timelines()
                        .keys()
                        .map(|t| t.to_string())
                        .filter(|t| t != "log_time"),
                );
            }
        }
    }
    out
}

#[test]
fn evaluation_recording_holds_every_episode() {
    let exp = common::exp("moving_stochastic", &["evaluation.protocol.episodes=3"]);
    let mut policy = baseline("straight", &exp.scenario, &exp.baselines).unwrap();
    let (_, episodes) = evaluate(&exp, policy.as_mut());
    let states: usize = episodes.iter().map(|e| e.trajectory.ownship.len()).sum();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eval.rrd");
    let mut rec = Recorder::create(&path, &exp, false, &Default::default()).unwrap();
    rec.log_episodes(&exp, &episodes).unwrap();
    rec.finish().unwrap();

    let e = decode(&path);
    for p in ["/map", "/map/bounds", "/map/goal/region", "/map/goal/point"] {
        assert!(
            e[p].static_rows >= 1 && e[p].temporal_rows == 0,
            "{p} is static: {:?}",
            e[p]
        );
    }
    assert!(
        !e.contains_key("/map/obstacles/circles"),
        "no obstacles in this case"
    );
    // The first view: every test trajectory, each episode's minimum separation and the
    // how-to text, all static so that every timeline shows them.
    for p in [
        "/map/test_paths/successes",
        "/map/test_paths/failures",
        "/min_separation",
        "/min_separation/above",
        "/min_separation/below",
        "/min_separation/axes",
        "/about",
    ] {
        assert!(
            e[p].static_rows == 1 && e[p].temporal_rows == 0,
            "{p} is static: {:?}",
            e.get(p)
        );
    }
    // Every step: positions, the heading arrow, the distance to the nearest hazard.
    for p in [
        "/map/ownship",
        "/map/intruders/1",
        "/map/intruders/3",
        "/eval/separation",
    ] {
        assert_eq!(e[p].temporal_rows, states, "{p}: one row per state");
        // Only the plotted series carries a (static) style: name, colour, width.
        assert_eq!(
            e[p].static_rows,
            usize::from(p == "/eval/separation"),
            "{p}"
        );
        let tl: Vec<&str> = e[p].timelines.iter().map(String::as_str).collect();
        assert_eq!(tl, ["episode", "eval_step", "sim_time"], "{p}");
    }
    // Components that rarely change are logged where they change (and at each episode's
    // start): the ownship's colour (red in conflict), its radius (its speed).
    let conflict_changes: usize = episodes
        .iter()
        .map(|ep| changes(&ep.trajectory.conflict))
        .sum();
    let radius_steps: usize = episodes.iter().map(radius_changes).sum();
    assert_eq!(
        e["/map/ownship/heading"].temporal_rows,
        states + conflict_changes,
        "an arrow per state, a colour per change"
    );
    assert_eq!(
        e["/map/ownship/body"].temporal_rows,
        3 + radius_steps + conflict_changes,
        "a disc per episode, a radius and a colour per change"
    );
    assert!(radius_steps == 3, "the straight policy keeps its speed");
    for p in [
        "/map/paths/ownship",
        "/map/paths/intruders",
        "/map/intruders/2/body",
        "/eval/min_separation",
        "/eval/success",
    ] {
        assert_eq!(e[p].temporal_rows, 3, "{p}: one row per episode");
    }
    assert!(
        !e.keys().any(|k| k.starts_with("/train")),
        "no training data in an eval recording"
    );
    // Zone rings: one per episode, plus a colour (and width) at each episode's start and
    // whenever the ownship enters or leaves the ring.
    let sep = exp.scenario.safety.separation_m;
    for j in 0..3 {
        let inside_changes: usize = episodes
            .iter()
            .map(|ep| {
                let tr = &ep.trajectory;
                let inside: Vec<bool> = (0..tr.ownship.len())
                    .map(|t| {
                        let (p, q) = (tr.ownship[t], tr.intruders[t * 3 + j]);
                        (((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt() as f64) < sep
                    })
                    .collect();
                changes(&inside)
            })
            .sum();
        assert_eq!(
            e[&format!("/map/intruders/{}/zone", j + 1)].temporal_rows,
            3 + inside_changes
        );
    }
}

/// Steps at which the ownship disc's radius (its speed, at least 4) is logged.
fn radius_changes(ep: &workbench::protocol::Episode) -> usize {
    let r: Vec<f32> = ep
        .trajectory
        .ownship
        .iter()
        .map(|o| o[3].max(4.0))
        .collect();
    changes(&r)
}

/// Values that differ from the one before, the first included.
fn changes<T: PartialEq>(v: &[T]) -> usize {
    (0..v.len()).filter(|&t| t == 0 || v[t] != v[t - 1]).count()
}

#[test]
fn run_recording_has_training_series_and_static_obstacles() {
    let exp = common::exp(
        "static_circle_inflated",
        &["evaluation.protocol.spacing_m=4000"],
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.rrd");
    let mut rec = Recorder::create(&path, &exp, true, &Default::default()).unwrap();
    for k in 1..=5u64 {
        let core = CoreMetrics {
            wall_time_s: k as f64,
            episode_return_mean: if k == 1 { f64::NAN } else { -10.0 + k as f64 },
            episode_length_mean: 100.0,
            success_rate: 0.5,
            steps_per_second: 1e4,
            conflict_steps: 3.0 * k as f64,
        };
        let own = PpoMetrics {
            policy_loss: 0.1,
            value_loss: 0.2,
            entropy: 1.4,
            approx_kl: 0.01,
            clip_fraction: 0.1,
            explained_variance: 0.5,
            learning_rate: 3e-4,
            grad_norm: 0.4,
            action_std: 0.9,
        };
        let row = LogRow::new(k * 2048, core, METRICS, own.values());
        rec.log_training_row(&row).unwrap();
    }
    let mut policy = baseline("velocity_obstacle", &exp.scenario, &exp.baselines).unwrap();
    let (_, episodes) = evaluate(&exp, policy.as_mut());
    assert_eq!(episodes.len(), 4, "one start per map side");
    rec.log_episodes(&exp, &episodes).unwrap();
    rec.finish().unwrap();

    let e = decode(&path);
    assert_eq!(e["/map/obstacles/circles"].static_rows, 1);
    assert_eq!(
        e["/map/obstacles/separation"].static_rows, 1,
        "75 m rings of the inflated case"
    );
    // NaN (no finished episode yet) is not logged.
    assert_eq!(e["/train/episode_return_mean"].temporal_rows, 4);
    assert_eq!(e["/train/entropy"].temporal_rows, 5);
    assert_eq!(
        e["/train/entropy"].timelines.iter().collect::<Vec<_>>(),
        ["step"]
    );
    assert!(
        e["/train/entropy"].static_rows >= 1,
        "series style is static"
    );
    // Wall-clock columns are not recorded: the same seed gives the same recording content.
    assert!(
        !e.contains_key("/train/step")
            && !e.contains_key("/train/wall_time_s")
            && !e.contains_key("/train/steps_per_second")
    );
    assert_eq!(e["/train/grad_norm"].temporal_rows, 5);
    let changed: usize = episodes
        .iter()
        .map(|ep| radius_changes(ep) + changes(&ep.trajectory.conflict))
        .sum();
    assert_eq!(e["/map/ownship/body"].temporal_rows, 4 + changed);
    let states: usize = episodes.iter().map(|e| e.trajectory.ownship.len()).sum();
    assert_eq!(e["/map/ownship"].temporal_rows, states);
    assert!(!e.contains_key("/map/intruders/1"));

    // The blueprint: every time-series view opens on the whole run (a time axis and a
    // visible range of its own), the time panel on `step`.
    let b = decode_store(&path, StoreKind::Blueprint);
    let views = |suffix: &str| b.keys().filter(|k| k.ends_with(suffix)).count();
    let plots = 1 + CORE
        .iter()
        .chain(METRICS)
        .filter_map(|m| match m.plot {
            Plot::Series { view, .. } => Some(view),
            _ => None,
        })
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    assert_eq!(views("/TimeAxis"), plots, "{:?}", b.keys());
    assert_eq!(views("/VisibleTimeRanges"), plots);
    assert_eq!(
        views("/ViewContents"),
        plots + 3,
        "plus map, minimum separation, text"
    );
    assert!(b.contains_key("/viewport") && b.contains_key("/time_panel"));
}

#[test]
fn an_evaluation_can_record_chosen_episodes_only() {
    use workbench::app::recording::EpisodeSelection;
    let exp = common::exp("moving_stochastic", &["evaluation.protocol.episodes=4"]);
    let mut policy = baseline("straight", &exp.scenario, &exp.baselines).unwrap();
    let (_, episodes) = evaluate(&exp, policy.as_mut());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eval.rrd");
    let mut rec = Recorder::create(&path, &exp, false, &Default::default()).unwrap();
    let chosen = EpisodeSelection::parse("1,3", 4).unwrap();
    rec.log_selected_episodes(&exp, &episodes, &chosen).unwrap();
    rec.finish().unwrap();
    let e = decode(&path);
    let states: usize = [1, 3]
        .iter()
        .map(|&k| episodes[k].trajectory.ownship.len())
        .sum();
    assert_eq!(
        e["/map/ownship"].temporal_rows, states,
        "episodes 1 and 3 only"
    );
    assert_eq!(e["/eval/min_separation"].temporal_rows, 2);
    assert_eq!(
        e["/map/test_paths/successes"].static_rows, 1,
        "the overview keeps all"
    );

    assert_eq!(
        EpisodeSelection::parse("3,17,200-202", 500).unwrap(),
        EpisodeSelection::Indices([3, 17, 200, 201, 202].into())
    );
    assert_eq!(
        EpisodeSelection::parse("failures", 500).unwrap(),
        EpisodeSelection::Failures
    );
    for bad in ["500", "x", "5-2", "1,,2", "-3"] {
        assert!(EpisodeSelection::parse(bad, 500).is_err(), "{bad}");
    }
}

/// `--record failures` of a multi-agent evaluation keeps every episode in which any aircraft
/// failed, not only its first agent's failures.
#[test]
fn a_multi_agent_recording_of_failures_keeps_any_aircraft_s() {
    use workbench::app::recording::EpisodeSelection;
    // The shipped shared policy: 166 / 200 all-agents successes, its failures spread over
    // the three aircraft.
    let exp = common::exp("multi_moving_mixed", &["evaluation.protocol.episodes=40"]);
    let ckpt = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("experiments/trained/multi_moving_mixed/seed1/checkpoint.ckpt");
    let (mut policy, _, _) = workbench::agents::load_policy(&ckpt, &exp.scenario).unwrap();
    let (_, episodes) = evaluate(&exp, policy.as_mut());
    let failed: std::collections::BTreeSet<usize> = episodes
        .iter()
        .filter(|e| !e.metrics.success)
        .map(|e| e.metrics.index)
        .collect();
    let first_failed: std::collections::BTreeSet<usize> = episodes
        .iter()
        .filter(|e| !e.metrics.success && e.metrics.agent == Some(0))
        .map(|e| e.metrics.index)
        .collect();
    assert!(
        failed.len() > first_failed.len(),
        "an episode where only a later aircraft failed: {failed:?} vs {first_failed:?}"
    );
    let rows: usize = episodes
        .iter()
        .filter(|e| e.metrics.agent == Some(0) && failed.contains(&e.metrics.index))
        .map(|e| e.flights.as_ref().unwrap().len())
        .sum();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eval.rrd");
    let mut rec = Recorder::create(&path, &exp, false, &Default::default()).unwrap();
    rec.log_selected_episodes(&exp, &episodes, &EpisodeSelection::Failures)
        .unwrap();
    rec.finish().unwrap();
    let e = decode(&path);
    assert_eq!(e["/map/intruders/1"].temporal_rows, rows);
    assert_eq!(e["/eval/min_separation"].temporal_rows, failed.len());
}

/// A multi-agent evaluation is recorded step by step once per episode, every aircraft its
/// own entity tree from the episode's first step to its last: an aircraft moves while it
/// flies and is cleared at the step after it left; scripted intruders move through the
/// whole episode; each aircraft's separation is its own series.
#[test]
fn a_multi_agent_recording_shows_every_aircraft_as_its_own_entity() {
    let exp = common::exp("multi_moving_mixed", &["evaluation.protocol.episodes=2"]);
    let mut policy = baseline("orca", &exp.scenario, &exp.baselines).unwrap();
    let (summary, episodes) = evaluate(&exp, policy.as_mut());
    assert_eq!(episodes.len(), 6, "two episodes × three agents");
    let flights: Vec<_> = episodes
        .iter()
        .filter(|e| e.metrics.agent == Some(0))
        .map(|e| {
            e.flights
                .clone()
                .expect("a multi-agent row carries the flights")
        })
        .collect();
    let rows: usize = flights.iter().map(|f| f.len()).sum();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("eval.rrd");
    let mut rec = Recorder::create(&path, &exp, false, &Default::default()).unwrap();
    rec.log_episodes(&exp, &episodes).unwrap();
    rec.finish().unwrap();
    let e = decode(&path);
    assert!(!e.contains_key("/map/ownship"), "no single ownship");
    let mut cleared = 0;
    for k in 0..3 {
        let states: usize = flights.iter().map(|f| f.aircraft[k].states.len()).sum();
        // One Clear per episode it left before the episode's end.
        let clears = flights
            .iter()
            .filter(|f| f.aircraft[k].states.len() < f.len())
            .count();
        cleared += clears;
        let p = format!("/map/aircraft/{k}");
        assert_eq!(e[&p].temporal_rows, states + clears, "{p}");
        for part in ["body", "heading", "zone"] {
            assert!(e.contains_key(&format!("{p}/{part}")), "{p}/{part}");
        }
        assert!(e.contains_key(&format!("/map/paths/aircraft/{k}")));
        let s = format!("/eval/aircraft/{k}/separation");
        assert_eq!(e[&s].temporal_rows, states + clears, "{s}");
    }
    assert!(cleared > 0, "some aircraft left before their episode ended");
    assert!(!e.contains_key("/map/aircraft/3"));
    // The scripted intruders move through every step of every episode.
    for j in 1..=3 {
        let p = format!("/map/intruders/{j}");
        assert_eq!(e[&p].temporal_rows, rows, "{p}");
    }
    assert!(
        !e.contains_key("/map/intruders/4"),
        "aircraft are not intruders"
    );
    assert_eq!(summary.multi.as_ref().unwrap().episodes, 2);
}
