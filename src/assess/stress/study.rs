//! A stress study of one policy: the first encounters of an assessment's set that it flies
//! without an NMAC under the model's own draws are searched for their most likely failure
//! (the tree search) and their failure probability is estimated (the cross-entropy
//! method), against plain Monte Carlo on the same encounters; optionally, differentially,
//! for the likeliest draws where the policy fails and another flies clean. Encounters are
//! shared out over the threads, each with its own copies of the policies.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::agents::Policy;
use crate::assess::EncounterModel;
use crate::assess::stress::cem::{CemSettings, estimate};
use crate::assess::stress::mcts::{MctsResult, MctsSettings, search};
use crate::assess::stress::subset::SubsetSettings;
use crate::assess::stress::uas::{PairSim, ResetDraws, UasSim};
use crate::assess::stress::{Failure, Simulator, rollout};

use crate::protocol::{Episode, EpisodeSpec, run_episode};
use crate::sim::scenario::ActionMode;
use crate::sim::{Env, make_env};

/// How a stress study runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StressSettings {
    /// Encounters searched.
    pub encounters: usize,
    /// Episodes an encounter must fly clean to be searched: its flight in the assessment
    /// (the model's own draws), then plain Monte Carlo episodes. 1: every encounter the
    /// policy flies clean; more: only those where failures are rare, where a search has to
    /// earn its keep.
    pub screen: usize,
    /// The tree search's episodes per encounter.
    pub search_episodes: usize,
    /// Plain Monte Carlo episodes per encounter (the baseline the search is measured
    /// against).
    pub monte_carlo: usize,
    /// The cross-entropy method's settings (its seed is offset per encounter).
    pub cem: CemSettings,
    /// Subset simulation's settings (its seed is offset per encounter, its episode cap the
    /// scenario's).
    pub subset: SubsetSettings,
    /// Also search for draws where the first policy fails and the second flies clean.
    pub differential: bool,
    /// Search the encounters' reset draws too ([`crate::assess::stress::uas::ResetDraws`]):
    /// the failure probability is then over them as well, given the encounter's origins.
    pub resets: bool,
    /// Worker threads.
    pub threads: usize,
    /// Seed of the searches.
    pub seed: u64,
}

/// What a study reports while it runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StressProgress {
    /// Encounters screened so far, and how many of them passed.
    Screened {
        /// Encounters screened.
        scanned: u64,
        /// Of which chosen.
        chosen: usize,
    },
    /// Encounters searched so far.
    Stressed(usize),
}

/// Plain Monte Carlo on one encounter.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct MonteCarlo {
    /// Episodes flown.
    pub episodes: u64,
    /// Of which failed (an NMAC).
    pub failures: u64,
    /// The first failing episode (1-based), if any.
    pub first_failure_at: Option<u64>,
}

/// One failure found, without its draws (they are in the playback).
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct FoundFailure {
    /// Log-likelihood of its disturbance draws under the model.
    pub log_likelihood: f64,
    /// Miss distance (m beyond the NMAC radius; ≤ 0).
    pub miss_m: f64,
    /// Steps of the episode.
    pub steps: usize,
    /// Episodes the search had simulated when it found it.
    pub found_after: u64,
}

impl From<&Failure> for FoundFailure {
    fn from(f: &Failure) -> Self {
        FoundFailure {
            log_likelihood: f.log_likelihood,
            miss_m: f.miss,
            steps: f.steps,
            found_after: f.found_after,
        }
    }
}

/// One stressed encounter's results.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct StressedEncounter {
    /// Encounter index in the assessment's set.
    pub encounter: u64,
    /// Its seed.
    pub seed: u64,
    /// The tree search's most likely failure.
    pub most_likely: Option<FoundFailure>,
    /// Its failing rollouts, episodes and first failure.
    pub search_failures: u64,
    /// Episodes the search simulated.
    pub search_episodes: u64,
    /// The first failing episode of the search (1-based), if any.
    pub search_first_failure_at: Option<u64>,
    /// The cross-entropy method's failure probability, with its interval.
    pub probability: f64,
    /// Lower end of the 95 % interval.
    pub probability_lower: f64,
    /// Upper end (`None`: no weighted failure).
    pub probability_upper: Option<f64>,
    /// Episodes the estimate simulated (fitting and final).
    pub estimate_episodes: u64,
    /// The estimate's first failing episode (1-based): the cross-entropy method as a search.
    pub estimate_first_failure_at: Option<u64>,
    /// The effective sample size of the estimate's failing weights (small: a few carry it).
    pub effective_failures: f64,
    /// The estimate's most likely failure.
    pub estimate_most_likely: Option<FoundFailure>,
    /// Subset simulation's failure probability, with its interval.
    pub subset_probability: f64,
    /// Lower end of the 95 % interval.
    pub subset_lower: f64,
    /// Upper end (`None`: no failure reached).
    pub subset_upper: Option<f64>,
    /// Its coefficient of variation.
    pub subset_cov: f64,
    /// Its levels (thresholds on the miss distance, m).
    pub subset_levels: Vec<f64>,
    /// Episodes subset simulation simulated.
    pub subset_episodes: u64,
    /// Its first failing episode (1-based), if any.
    pub subset_first_failure_at: Option<u64>,
    /// Its most likely failure.
    pub subset_most_likely: Option<FoundFailure>,
    /// Plain Monte Carlo on the same encounter.
    pub monte_carlo: MonteCarlo,
    /// Episodes plain Monte Carlo needs per failure — `1 / p̂` from its own count where it
    /// saw one — over the episodes the fastest search (tree, cross-entropy or subset) needed for its
    /// first failure. Where Monte Carlo saw none in `M` episodes, a lower bound: the rule of
    /// three's 95 % upper limit `p ≤ 3 / M` makes it need at least `M / 3` (`speedup_bound`).
    pub speedup: Option<f64>,
    /// `speedup` is a lower bound (Monte Carlo saw no failure).
    pub speedup_bound: bool,
    /// Differential: the likeliest draws where this policy fails and the other flies clean.
    pub differential: Option<FoundFailure>,
    /// …and the other way round.
    pub differential_reverse: Option<FoundFailure>,
}

/// What a study found, and the failing episodes to play back.
pub struct StressOutcome {
    /// Each stressed encounter, in encounter order.
    pub encounters: Vec<StressedEncounter>,
    /// Encounters scanned to find them (the others failed in the screening).
    pub scanned: u64,
    /// Episodes the screening flew.
    pub screening_episodes: u64,
    /// Each most likely failure flown again from its draws, with its label: the policy's
    /// failures, then the differential ones (the second policy's flight beside the first's).
    pub episodes: Vec<(String, Episode)>,
}

/// Flies the failure found with `draws` again, as a whole episode (for its playback);
/// `None` when it does not fail again — a policy whose actions depend on more than the
/// state (the search resumed episodes from copies of the environment only).
fn replay(
    model: &EncounterModel,
    policy: &mut dyn Policy,
    spec: &EpisodeSpec,
    found: &Failure,
) -> Option<Episode> {
    let mut env = make_env(&model.scenario, spec.seed);
    env.unwrapped_mut().force_draws(&found.draws);
    let mut spec = *spec;
    if !found.reset.is_empty() {
        let r = ResetDraws::of(&model.scenario, &spec)?;
        spec.start = r.apply(&found.reset, &mut env).or(spec.start);
    }
    let ep = run_episode(&mut env, policy, &spec, ActionMode::Mean);
    let failed = crate::sim::scenario::Safety::within(
        ep.metrics.min_separation_m as f64,
        model.scenario.safety.nmac_m(),
    );
    failed.then_some(ep)
}

/// Flies `found` again ([`replay`]) and keeps it under `label` in `episodes`; `false` when
/// it did not fail again (nothing found: `true`).
fn replayed(
    model: &EncounterModel,
    policy: &mut dyn Policy,
    spec: &EpisodeSpec,
    found: &Option<Failure>,
    label: String,
    episodes: &mut Vec<(String, Episode)>,
) -> bool {
    let Some(f) = found else { return true };
    match replay(model, policy, spec, f) {
        Some(ep) => {
            episodes.push((label, ep));
            true
        }
        None => false,
    }
}

/// `episodes` plain Monte Carlo episodes of `sim` (`stop`: until the first failure).
fn monte_carlo(sim: &mut UasSim<'_>, episodes: usize, seed: u64, stop: bool) -> MonteCarlo {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut mc = MonteCarlo {
        episodes: 0,
        failures: 0,
        first_failure_at: None,
    };
    for _ in 0..episodes {
        mc.episodes += 1;
        let reset: Vec<f64> = (0..sim.reset_draws())
            .map(|_| StandardNormal.sample(&mut rng))
            .collect();
        let start = sim.start(&reset);
        let (_, _, miss, _) = rollout(sim, start, &mut rng, usize::MAX);
        if miss <= 0.0 {
            mc.failures += 1;
            mc.first_failure_at.get_or_insert(mc.episodes);
            if stop {
                break;
            }
        }
    }
    mc
}

/// See [`StressedEncounter::speedup`]: the speedup over the fastest search's first
/// failure (`first`) and whether it is a lower bound.
fn speedup(mc: &MonteCarlo, first: Option<u64>) -> (Option<f64>, bool) {
    // Plain Monte Carlo's own rate, not an estimate: the cross-entropy one runs low on
    // rare encounters (its proposal can miss a failure mode Monte Carlo finds).
    let Some(first) = first else {
        return (None, false);
    };
    if mc.failures > 0 {
        let per_failure = mc.episodes as f64 / mc.failures as f64;
        (Some(per_failure / first as f64), false)
    } else if mc.episodes > 0 {
        (Some(mc.episodes as f64 / 3.0 / first as f64), true)
    } else {
        (None, false)
    }
}

/// The first `s.encounters` encounters of `model` whose flight in the assessment and whose
/// `s.screen − 1` further Monte Carlo episodes all fly clean, screened in parallel batches
/// in encounter order (the choice does not depend on the thread count), and the episodes
/// the screening flew.
fn screen(
    model: &EncounterModel,
    fork: &dyn Fn(usize) -> Result<Box<dyn Policy + Send>, String>,
    s: &StressSettings,
    progress: &(dyn Fn(StressProgress) + Sync),
) -> Result<(Vec<EpisodeSpec>, u64, u64), String> {
    let threads = s.threads.max(1);
    let mut copies = (0..threads)
        .map(|_| fork(0))
        .collect::<Result<Vec<_>, _>>()?;
    let (mut chosen, mut scanned, mut flown_all) = (Vec::new(), 0u64, 0u64);
    let limit = 100 * s.encounters as u64 + 100;
    let mut i = 0u64;
    while chosen.len() < s.encounters && i < limit {
        let batch: Vec<u64> = (i..(i + 4 * threads as u64).min(limit)).collect();
        i += batch.len() as u64;
        let next = AtomicUsize::new(0);
        let verdicts: Mutex<Vec<(u64, bool, u64)>> = Mutex::new(Vec::new());
        std::thread::scope(|scope| {
            for p in copies.iter_mut() {
                let (next, verdicts, batch) = (&next, &verdicts, &batch);
                scope.spawn(move || {
                    while let Some(&index) = batch.get(next.fetch_add(1, Relaxed)) {
                        let spec = model.spec(index);
                        // The model's own draws: the encounter as the assessment flew it.
                        let mut env = make_env(&model.scenario, spec.seed);
                        let ep = run_episode(&mut env, p.as_mut(), &spec, ActionMode::Mean);
                        let mut clean = !crate::sim::scenario::Safety::within(
                            ep.metrics.min_separation_m as f64,
                            model.scenario.safety.nmac_m(),
                        );
                        let mut flown = 1;
                        if clean && s.screen > 1 {
                            let mut sim = UasSim::new(model.scenario.clone(), p.as_mut(), spec)
                                .searching_resets(s.resets);
                            let mc = monte_carlo(
                                &mut sim,
                                s.screen - 1,
                                s.seed.wrapping_add(spec.seed) ^ 0x5c7ee7,
                                true,
                            );
                            flown += mc.episodes;
                            clean = mc.failures == 0;
                        }
                        verdicts
                            .lock()
                            .expect("verdicts")
                            .push((index, clean, flown));
                    }
                });
            }
        });
        let mut v = verdicts.into_inner().expect("verdicts");
        v.sort_by_key(|x| x.0);
        for (index, clean, flown) in v {
            if chosen.len() < s.encounters {
                scanned += 1;
                flown_all += flown;
                if clean {
                    chosen.push(model.spec(index));
                }
            }
        }
        progress(StressProgress::Screened {
            scanned,
            chosen: chosen.len(),
        });
    }
    Ok((chosen, scanned, flown_all))
}

/// Stresses `policies[0]` (and, differentially, against `policies[1]`) on the first
/// `settings.encounters` encounters of `model` it flies clean.
pub fn stress(
    model: &EncounterModel,
    policies: &[Box<dyn Policy>],
    names: &[String],
    s: &StressSettings,
    progress: &(dyn Fn(StressProgress) + Sync),
) -> Result<StressOutcome, String> {
    let fork = |i: usize| -> Result<Box<dyn Policy + Send>, String> {
        policies[i]
            .fork()
            .ok_or_else(|| format!("{}: cannot be copied for a stress search", names[i]))
    };
    let (chosen, scanned, screening_episodes) = screen(model, &fork, s, progress)?;
    let differential = s.differential && policies.len() > 1;
    let next = AtomicUsize::new(0);
    type Done = (usize, StressedEncounter, Vec<(String, Episode)>, bool);
    let results: Mutex<Vec<Done>> = Mutex::new(Vec::new());
    let done = AtomicUsize::new(0);
    let mut copies = Vec::new();
    for _ in 0..s.threads.clamp(1, chosen.len().max(1)) {
        let a = fork(0)?;
        let b = if differential { Some(fork(1)?) } else { None };
        copies.push((a, b));
    }
    std::thread::scope(|scope| {
        for (mut a, mut b) in copies {
            let (next, results, done, chosen) = (&next, &results, &done, &chosen);
            scope.spawn(move || {
                loop {
                    let k = next.fetch_add(1, Relaxed);
                    let Some(spec) = chosen.get(k).copied() else {
                        break;
                    };
                    let seed = s.seed.wrapping_add(spec.seed);
                    let mut sim = UasSim::new(model.scenario.clone(), a.as_mut(), spec)
                        .searching_resets(s.resets);
                    let mcts = search(
                        &mut sim,
                        &MctsSettings {
                            iterations: s.search_episodes,
                            seed,
                            ..MctsSettings::default()
                        },
                    );
                    let cem = estimate(
                        &mut sim,
                        &CemSettings {
                            seed: seed ^ 0x5eed,
                            ..s.cem
                        },
                    );
                    let sub = crate::assess::stress::subset::estimate(
                        &mut sim,
                        &SubsetSettings {
                            seed: seed ^ 0x50b5e7,
                            max_steps: model.scenario.episode.max_steps as usize,
                            ..s.subset
                        },
                    );
                    let mc = monte_carlo(&mut sim, s.monte_carlo, seed ^ 0xc0ffee, false);
                    drop(sim);
                    let mut episodes = Vec::new();
                    let mut replays = replayed(
                        model,
                        a.as_mut(),
                        &spec,
                        &mcts.most_likely,
                        format!("{}: encounter {}", names[0], spec.index),
                        &mut episodes,
                    );
                    let (mut diff, mut diff_rev) = (None, None);
                    if let Some(b) = b.as_mut() {
                        let pair = |x: &mut dyn Policy, y: &mut dyn Policy| -> MctsResult {
                            let mut sim = PairSim {
                                a: UasSim::new(model.scenario.clone(), x, spec)
                                    .searching_resets(s.resets),
                                b: UasSim::new(model.scenario.clone(), y, spec)
                                    .searching_resets(s.resets),
                            };
                            search(
                                &mut sim,
                                &MctsSettings {
                                    iterations: s.search_episodes,
                                    seed: seed ^ 0xd1ff,
                                    ..MctsSettings::default()
                                },
                            )
                        };
                        let label = |x: &str, y: &str| {
                            format!("{x} fails, {y} clean: encounter {}", spec.index)
                        };
                        let r = pair(a.as_mut(), b.as_mut());
                        replays &= replayed(
                            model,
                            a.as_mut(),
                            &spec,
                            &r.most_likely,
                            label(&names[0], &names[1]),
                            &mut episodes,
                        );
                        diff = r.most_likely.as_ref().map(FoundFailure::from);
                        let r = pair(b.as_mut(), a.as_mut());
                        replays &= replayed(
                            model,
                            b.as_mut(),
                            &spec,
                            &r.most_likely,
                            label(&names[1], &names[0]),
                            &mut episodes,
                        );
                        diff_rev = r.most_likely.as_ref().map(FoundFailure::from);
                    }
                    let firsts = [
                        mcts.first_failure_at,
                        cem.first_failure_at,
                        sub.first_failure_at,
                    ];
                    let (speedup, speedup_bound) = speedup(&mc, firsts.into_iter().flatten().min());
                    let e = StressedEncounter {
                        encounter: spec.index as u64,
                        seed: spec.seed,
                        most_likely: mcts.most_likely.as_ref().map(FoundFailure::from),
                        search_failures: mcts.failures,
                        search_episodes: mcts.episodes,
                        search_first_failure_at: mcts.first_failure_at,
                        probability: cem.probability,
                        probability_lower: cem.lower,
                        probability_upper: cem.upper,
                        estimate_episodes: cem.episodes,
                        estimate_first_failure_at: cem.first_failure_at,
                        effective_failures: cem.effective_failures,
                        estimate_most_likely: cem.most_likely.as_ref().map(FoundFailure::from),
                        subset_probability: sub.probability,
                        subset_lower: sub.lower,
                        subset_upper: sub.upper,
                        subset_cov: sub.cov,
                        subset_levels: sub.levels.clone(),
                        subset_episodes: sub.episodes,
                        subset_first_failure_at: sub.first_failure_at,
                        subset_most_likely: sub.most_likely.as_ref().map(FoundFailure::from),
                        speedup,
                        speedup_bound,
                        monte_carlo: mc,
                        differential: diff,
                        differential_reverse: diff_rev,
                    };
                    results
                        .lock()
                        .expect("results")
                        .push((k, e, episodes, replays));
                    progress(StressProgress::Stressed(done.fetch_add(1, Relaxed) + 1));
                }
            });
        }
    });
    let mut all = results.into_inner().expect("results");
    all.sort_by_key(|(k, _, _, _)| *k);
    let mut encounters = Vec::new();
    let mut episodes = Vec::new();
    for (_, e, eps, replays) in all {
        if !replays {
            return Err(format!(
                "encounter {}: a failure the search found does not fail again when flown from \
                 its draws — the policy's actions depend on more than the state, which the \
                 search cannot resume",
                e.encounter
            ));
        }
        encounters.push(e);
        episodes.extend(eps);
    }
    Ok(StressOutcome {
        encounters,
        scanned,
        screening_episodes,
        episodes,
    })
}
