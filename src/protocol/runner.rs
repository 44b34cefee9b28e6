//! Flying a protocol's episodes with a policy, on every core: the test protocol, the
//! validation protocol, any list of episode specs. Each episode depends only on its spec,
//! so the result is the same on any number of threads.

use std::sync::Arc;

use crate::agents::Policy;
use crate::experiment::Experiment;
use crate::protocol::episodes::{Episode, EpisodeSpec, episodes, run_episode};
use crate::protocol::multi::{MultiEpisode, MultiSummary, run_multi_episode};
use crate::protocol::stats::wilson_interval;
use crate::protocol::summary::{EpisodeMetrics, SPREADS, Smoothness, Spread, Summary};
use crate::sim::scenario::{ActionMode, Protocol};
use crate::sim::{Env, make_env};

/// Runs the experiment's protocol with `policy`. Returns the summary and every episode.
pub fn evaluate(exp: &Arc<Experiment>, policy: &mut dyn Policy) -> (Summary, Vec<Episode>) {
    evaluate_until(exp, policy, &|| false).expect("never stopped")
}

/// [`evaluate`], abandoned (`None`) as soon as `stop` says so between two episodes — how
/// Ctrl-C during a run's final evaluation is honoured.
pub fn evaluate_until(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    stop: &dyn Fn() -> bool,
) -> Option<(Summary, Vec<Episode>)> {
    let specs = episodes(&exp.scenario);
    let n = specs.len();
    let protocol = match exp.scenario.evaluation.protocol {
        Protocol::BoundaryStarts { spacing_m } => {
            format!("{n} boundary starts every {spacing_m} m")
        }
        Protocol::SeededEpisodes { episodes } => {
            format!(
                "{episodes} episodes, seeds {}..",
                exp.scenario.evaluation.seed
            )
        }
    };
    evaluate_episodes(exp, policy, &specs, protocol, stop)
}

/// The validation protocol's summary ([`crate::protocol::episodes::validation_episodes`]):
/// what training may choose a policy by.
pub fn evaluate_validation(exp: &Arc<Experiment>, policy: &mut dyn Policy, n: usize) -> Summary {
    let specs = crate::protocol::episodes::validation_episodes(&exp.scenario, n);
    let label = format!("validation: {n} episodes disjoint from the test protocol");
    evaluate_episodes(exp, policy, &specs, label, &|| false)
        .expect("never stopped")
        .0
}

/// Threads a protocol's episodes run on: `run.threads` where the experiment sets it (one
/// per training when trainings share the machine), else the machine's cores.
fn eval_threads(exp: &Experiment, episodes: usize) -> usize {
    exp.run.threads().clamp(1, episodes.max(1))
}

/// Flies every episode of `specs`, in order; `None` when `stop` said so first. Each
/// episode depends only on its spec (the environment and the policy are reseeded per
/// episode), so the episodes are shared out among [`eval_threads`] threads — copies of
/// `policy` ([`Policy::fork`]) with their own environment — and the result is the same on
/// any number of them. Only the calling thread asks `stop`.
fn fly(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    specs: &[EpisodeSpec],
    stop: &dyn Fn() -> bool,
) -> Option<Vec<Episode>> {
    let mode = exp.scenario.evaluation.actions;
    let make = || {
        let mut env = make_env(&exp.scenario, exp.scenario.evaluation.seed);
        // The nominal scenario unless the file asks for its distributions here too.
        env.unwrapped_mut()
            .randomize(exp.scenario.evaluation.randomized);
        env
    };
    share_out(exp, policy, specs, stop, make, |env, policy, spec| {
        run_episode(env, policy, spec, mode)
    })
}

/// [`fly`] for a multi-agent scenario: every episode with `policy` on each learning aircraft
/// and the `[[aircraft]]` controllers on the others.
fn fly_multi(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    specs: &[EpisodeSpec],
    stop: &dyn Fn() -> bool,
) -> Option<Vec<MultiEpisode>> {
    let mode = exp.scenario.evaluation.actions;
    let make = || {
        let env = crate::sim::MultiEnv::new(exp.scenario.clone(), exp.scenario.evaluation.seed);
        (
            env,
            crate::agents::aircraft_pilots(&exp.scenario, &exp.baselines),
        )
    };
    share_out(
        exp,
        policy,
        specs,
        stop,
        make,
        |(env, pilots), policy, spec| run_multi_episode(env, policy, pilots, spec, mode),
    )
}

/// Runs `run` on every spec, shared among threads, each with its own context from `make`
/// and its own copy of the policy; results in spec order.
fn share_out<C, T: Send>(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    specs: &[EpisodeSpec],
    stop: &dyn Fn() -> bool,
    make: impl Fn() -> C + Sync,
    run: impl Fn(&mut C, &mut dyn Policy, &EpisodeSpec) -> T + Sync,
) -> Option<Vec<T>> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};
    let threads = eval_threads(exp, specs.len());
    let forks: Vec<Box<dyn Policy + Send>> = (1..threads).map_while(|_| policy.fork()).collect();
    let next = AtomicUsize::new(0);
    let abandoned = AtomicBool::new(false);
    // One participant's share: episodes taken one at a time until none is left or the run
    // is abandoned. Helpers pass a `stop` that never fires; only the caller's is real.
    let share = |policy: &mut dyn Policy, stop: &dyn Fn() -> bool| {
        let mut ctx = make();
        let mut done = Vec::new();
        while !abandoned.load(Relaxed) {
            if stop() {
                abandoned.store(true, Relaxed);
                break;
            }
            let i = next.fetch_add(1, Relaxed);
            let Some(spec) = specs.get(i) else { break };
            done.push((i, run(&mut ctx, policy, spec)));
        }
        done
    };
    let mut slots: Vec<Option<T>> = (0..specs.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let helpers: Vec<_> = forks
            .into_iter()
            .map(|mut p| scope.spawn(move || share(p.as_mut(), &|| false)))
            .collect();
        let mut done = share(policy, stop);
        for h in helpers {
            match h.join() {
                Ok(theirs) => done.extend(theirs),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        for (i, e) in done {
            slots[i] = Some(e);
        }
    });
    if abandoned.load(Relaxed) {
        return None;
    }
    Some(
        slots
            .into_iter()
            .map(|e| e.expect("every episode was flown"))
            .collect(),
    )
}

/// Flies `specs` with `policy` (the experiment's action mode) and summarises them; `None`
/// when `stop` said so before the last episode.
pub fn evaluate_episodes(
    exp: &Arc<Experiment>,
    policy: &mut dyn Policy,
    specs: &[EpisodeSpec],
    protocol: String,
    stop: &dyn Fn() -> bool,
) -> Option<(Summary, Vec<Episode>)> {
    let mode = exp.scenario.evaluation.actions;
    let (runs, multi) = if exp.scenario.is_multi() {
        let episodes = fly_multi(exp, policy, specs, stop)?;
        let multi = MultiSummary::of(&episodes, exp.scenario.aircraft.len());
        let runs = episodes.into_iter().flat_map(|e| e.agents).collect();
        (runs, Some(multi))
    } else {
        (fly(exp, policy, specs, stop)?, None)
    };
    let mean_action_episode = (mode == ActionMode::Sampled && multi.is_none()).then(|| {
        let mut env = make_env(&exp.scenario, exp.scenario.evaluation.seed);
        run_episode(&mut env, policy, &specs[0], ActionMode::Mean).metrics
    });
    let metrics: Vec<EpisodeMetrics> = runs.iter().map(|e| e.metrics.clone()).collect();
    let n = metrics.len();
    let successes = metrics.iter().filter(|m| m.success).count();
    let summary = Summary {
        experiment: exp.scenario.name.clone(),
        policy: policy.name(),
        policy_settings: policy.settings(),
        protocol,
        actions: mode,
        episodes: n,
        successes,
        success_rate: successes as f64 / n.max(1) as f64,
        success_interval: Some(wilson_interval(successes, n)),
        goal_reached: metrics.iter().filter(|m| m.goal_reached).count(),
        conflict_episodes: metrics.iter().filter(|m| m.conflict_steps > 0).count(),
        conflict_steps: metrics.iter().map(|m| m.conflict_steps as u64).sum(),
        truncated: metrics.iter().filter(|m| m.truncated).count(),
        separation_m: exp.scenario.safety.separation_m,
        spreads: SPREADS
            .iter()
            .map(|s| {
                (
                    s.key.to_string(),
                    Spread::of(metrics.iter().filter_map(s.of)),
                )
            })
            .collect(),
        smoothness: Smoothness::of(runs.iter().map(|e| &e.trajectory)),
        mean_return: metrics.iter().map(|m| m.return_).sum::<f64>() / n.max(1) as f64,
        mean_action_episode,
        per_episode: metrics,
        multi,
    };
    Some((summary, runs))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_threads(name: &str, threads: usize, episodes: u32) -> Arc<Experiment> {
        let overrides = [
            format!("run.threads={threads}"),
            format!("evaluation.protocol.episodes={episodes}"),
        ];
        let seeded = name.starts_with("moving");
        let set: &[String] = if seeded { &overrides } else { &overrides[..1] };
        Arc::new(crate::experiment::load(name, std::path::Path::new("no-such-dir"), set).unwrap())
    }

    #[test]
    fn episodes_shared_among_threads_give_the_serial_result() {
        for name in ["static_circle_noisy_position", "moving_stochastic"] {
            let score = |threads: usize| {
                let exp = on_threads(name, threads, 40);
                let mut p =
                    crate::agents::baseline("velocity_obstacle", &exp.scenario, &exp.baselines)
                        .unwrap();
                let s = evaluate(&exp, p.as_mut()).0;
                serde_json::to_string(&s.per_episode).unwrap()
            };
            let serial = score(1);
            assert_eq!(score(2), serial, "{name}: 2 threads");
            assert_eq!(score(5), serial, "{name}: 5 threads");
        }
        // The thread count is capped by the episodes.
        assert_eq!(eval_threads(&on_threads("moving_stochastic", 8, 3), 3), 3);
        assert_eq!(eval_threads(&on_threads("moving_stochastic", 8, 3), 0), 1);
    }

    #[test]
    fn a_stop_abandons_a_parallel_evaluation() {
        let exp = on_threads("moving_stochastic", 2, 200);
        let mut p = crate::agents::baseline("straight", &exp.scenario, &exp.baselines).unwrap();
        let asked = std::cell::Cell::new(0);
        let stop = || {
            asked.set(asked.get() + 1);
            asked.get() > 3
        };
        assert!(evaluate_until(&exp, p.as_mut(), &stop).is_none());
        assert!(evaluate_until(&exp, p.as_mut(), &|| false).is_some());
    }
}
