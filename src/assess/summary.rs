//! The figures of an assessment (`assessment.json`): per policy the risk ratio and the
//! loss-of-well-clear ratio against the unequipped reference with their intervals, the
//! event rates, the unnecessary-manoeuvre and induced-conflict rates, the path and time
//! cost, and McNemar's test between every two policies.

use serde::Serialize;

use crate::assess::run::{Outcome, PolicyTally, Tally};
use crate::assess::stats::{Paired, Ratio, mcnemar_one_sided};
use crate::protocol::wilson_interval;

/// A rate with its 95 % Wilson interval (it holds at 0 and at n events).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Rate {
    /// Events.
    pub events: u64,
    /// Trials.
    pub of: u64,
    /// events / of (0 when there was no trial).
    pub value: f64,
    /// Lower end of the interval.
    pub lower: f64,
    /// Upper end of the interval.
    pub upper: f64,
}

impl Rate {
    /// `events` of `of`.
    pub fn of(events: u64, of: u64) -> Self {
        let [lower, upper] = wilson_interval(events as usize, of as usize);
        Rate {
            events,
            of,
            value: events as f64 / of.max(1) as f64,
            lower,
            upper,
        }
    }
}

/// A target the literature quotes for a ratio.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Target {
    /// Which ratio.
    pub ratio: &'static str,
    /// The largest value that meets it.
    pub at_most: f64,
    /// Where it is stated.
    pub source: &'static str,
}

/// The risk-ratio targets for non-cooperative intruders (the paper's intruders broadcast
/// nothing: the ownship is assumed to observe them): ASTM F3442/F3442M's detect-and-avoid
/// performance standard for small UAS, as the UK CAA's CAP 3015 (requirement DAA02) and
/// the ASSURE A65 report quote them. (Cooperative intruders: NMAC ≤ 0.18, LoWC ≤ 0.4.)
pub const TARGETS: [Target; 2] = [
    Target {
        ratio: "risk_ratio",
        at_most: 0.3,
        source: "UK CAA CAP 3015, requirement DAA02 (non-cooperative intruders); ASSURE A65 attributes it to ASTM F3442/F3442M",
    },
    Target {
        ratio: "well_clear_ratio",
        at_most: 0.5,
        source: "UK CAA CAP 3015, requirement DAA02 (non-cooperative intruders); ASSURE A65 attributes it to ASTM F3442/F3442M",
    },
];

/// The unequipped reference's own figures.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ReferenceSummary {
    /// Its name.
    pub name: String,
    /// Successes.
    pub success: Rate,
    /// Near-mid-air collisions.
    pub nmac: Rate,
    /// Losses of well clear.
    pub lowc: Rate,
    /// Conflict episodes.
    pub conflict: Rate,
}

/// One policy's figures.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct PolicySummary {
    /// Its name.
    pub name: String,
    /// P(NMAC | policy) / P(NMAC | reference).
    pub risk_ratio: Ratio,
    /// P(LoWC | policy) / P(LoWC | reference).
    pub well_clear_ratio: Ratio,
    /// Conflict episodes over the reference's.
    pub conflict_ratio: Ratio,
    /// Successes.
    pub success: Rate,
    /// Near-mid-air collisions.
    pub nmac: Rate,
    /// Losses of well clear.
    pub lowc: Rate,
    /// Conflict episodes.
    pub conflict: Rate,
    /// NMACs the reference did not have, per encounter.
    pub induced_nmac: Rate,
    /// Conflict episodes where the reference had none, per encounter.
    pub induced_conflict: Rate,
    /// Encounters the reference flew clean (no LoWC) where the policy's path departed from
    /// the reference's by more than the threshold, per such encounter.
    pub unnecessary_manoeuvre: Rate,
    /// Mean path length over the reference's, where both reached the goal.
    pub path_ratio: Option<f64>,
    /// Mean extra flight time over the reference's (s), where both reached the goal.
    pub extra_time_s: Option<f64>,
    /// The raw counts.
    pub counts: PolicyTally,
}

/// McNemar's exact one-sided test of "`better` fails less often than `than`" on the
/// shared encounters (a failure: no success).
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Comparison {
    /// The policy claimed better.
    pub better: String,
    /// The policy it is compared with.
    pub than: String,
    /// Encounters only `better` failed.
    pub better_fails_alone: u64,
    /// Encounters only `than` failed.
    pub than_fails_alone: u64,
    /// P(X ≤ better_fails_alone), X ~ Binomial(discordant, ½).
    pub p_value: f64,
}

/// The ratios after the first `encounters` encounters (the convergence figure).
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ConvergencePoint {
    /// Encounters so far.
    pub encounters: u64,
    /// Each policy's risk ratio so far.
    pub risk_ratio: Vec<Ratio>,
    /// Each policy's loss-of-well-clear ratio so far.
    pub well_clear_ratio: Vec<Ratio>,
}

/// What `assessment.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Assessment {
    /// The experiment.
    pub experiment: String,
    /// The encounter distribution sampled, in words.
    pub distribution: String,
    /// Seed of encounter 0 (encounter i: this + i).
    pub first_seed: u64,
    /// Encounters flown (paired: every policy and the reference flew each).
    pub encounters: u64,
    /// Episodes simulated.
    pub episodes: u64,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// The NMAC radius (m).
    pub nmac_m: f64,
    /// The well-clear radius (m).
    pub well_clear_m: f64,
    /// The unnecessary-manoeuvre threshold (m).
    pub deviation_m: f64,
    /// The interval methods, named.
    pub intervals: &'static str,
    /// The targets quoted.
    pub targets: [Target; 2],
    /// The reference.
    pub reference: ReferenceSummary,
    /// Each policy.
    pub policies: Vec<PolicySummary>,
    /// Every ordered pair of policies.
    pub comparisons: Vec<Comparison>,
    /// The ratios as the encounters accumulated.
    pub convergence: Vec<ConvergencePoint>,
    /// The stress test, when one ran.
    pub stress: Option<StressReport>,
    /// The robustness suite, when one ran.
    pub suite: Option<SuiteReport>,
}

/// A stress test's figures ([`crate::assess::stress::study`]).
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct StressReport {
    /// The policy stressed.
    pub policy: String,
    /// The policy it was set against differentially, if any.
    pub against: Option<String>,
    /// Encounters scanned for ones the policy flies clean in the screening.
    pub scanned: u64,
    /// Episodes a searched encounter flew clean first: its flight in the assessment, then
    /// plain Monte Carlo (`--stress-screen`).
    pub screen: u64,
    /// Episodes the screening flew (counted in `episodes`).
    pub screening_episodes: u64,
    /// Whether the reset draws were searched too (`--stress-resets`).
    pub resets: bool,
    /// Each stressed encounter.
    pub encounters: Vec<crate::assess::stress::study::StressedEncounter>,
    /// Each encounter's speedup where a failure was found
    /// ([`crate::assess::stress::study::StressedEncounter::speedup`]).
    pub speedups: Vec<f64>,
    /// Every episode the stress test simulated (searches, estimates, Monte Carlo).
    pub episodes: u64,
}

/// The interval methods, as the report names them.
pub const INTERVALS: &str = "rates: Wilson score (95 %); ratios of paired proportions: Bonett & Price (2006) \
     hybrid Wilson score (95 %); A better than B: McNemar's exact one-sided test on discordant encounters";

fn paired_induced(p: &Paired) -> Rate {
    Rate::of(p.only_system, p.n)
}

fn policy_summary(name: &str, t: &PolicyTally) -> PolicySummary {
    let n = t.nmac.n;
    PolicySummary {
        name: name.to_string(),
        risk_ratio: t.nmac.ratio(),
        well_clear_ratio: t.lowc.ratio(),
        conflict_ratio: t.conflict.ratio(),
        success: Rate::of(t.successes, n),
        nmac: Rate::of(t.nmac.system(), n),
        lowc: Rate::of(t.lowc.system(), n),
        conflict: Rate::of(t.conflict.system(), n),
        induced_nmac: paired_induced(&t.nmac),
        induced_conflict: paired_induced(&t.conflict),
        unnecessary_manoeuvre: Rate::of(t.unnecessary, t.reference_clean),
        path_ratio: (t.both_goal > 0).then(|| t.path_ratio_sum / t.both_goal as f64),
        extra_time_s: (t.both_goal > 0).then(|| t.extra_time_sum_s / t.both_goal as f64),
        counts: t.clone(),
    }
}

/// Facts of the set that are not in its outcome.
#[derive(Debug, Clone)]
pub struct Context {
    /// The experiment.
    pub experiment: String,
    /// The encounter distribution, in words.
    pub distribution: String,
    /// Seed of encounter 0.
    pub first_seed: u64,
    /// The reference's name.
    pub reference: String,
    /// The policies' names.
    pub policies: Vec<String>,
    /// NMAC radius (m).
    pub nmac_m: f64,
    /// Well-clear radius (m).
    pub well_clear_m: f64,
    /// Unnecessary-manoeuvre threshold (m).
    pub deviation_m: f64,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// The assessment of an encounter set's outcome.
pub fn summarize(ctx: &Context, o: &Outcome) -> Assessment {
    let t = &o.total;
    let r = &t.reference;
    let reference = ReferenceSummary {
        name: ctx.reference.clone(),
        success: Rate::of(r.successes, r.n),
        nmac: Rate::of(r.nmac, r.n),
        lowc: Rate::of(r.lowc, r.n),
        conflict: Rate::of(r.conflict, r.n),
    };
    let policies = ctx
        .policies
        .iter()
        .zip(&t.policies)
        .map(|(n, p)| policy_summary(n, p))
        .collect();
    let mut comparisons = Vec::new();
    for (a, an) in ctx.policies.iter().enumerate() {
        for (b, bn) in ctx.policies.iter().enumerate() {
            if a != b {
                let (fa, fb) = (t.fails_alone[a][b], t.fails_alone[b][a]);
                comparisons.push(Comparison {
                    better: an.clone(),
                    than: bn.clone(),
                    better_fails_alone: fa,
                    than_fails_alone: fb,
                    p_value: mcnemar_one_sided(fa, fb),
                });
            }
        }
    }
    Assessment {
        experiment: ctx.experiment.clone(),
        distribution: ctx.distribution.clone(),
        first_seed: ctx.first_seed,
        encounters: o.flown,
        episodes: o.episodes,
        seconds: ctx.seconds,
        nmac_m: ctx.nmac_m,
        well_clear_m: ctx.well_clear_m,
        deviation_m: ctx.deviation_m,
        intervals: INTERVALS,
        targets: TARGETS,
        reference,
        policies,
        comparisons,
        convergence: convergence(&o.chunks, &o.bounds),
        stress: None,
        suite: None,
    }
}

/// The cumulative ratios after every chunk.
pub fn convergence(chunks: &[Tally], bounds: &[u64]) -> Vec<ConvergencePoint> {
    let Some(first) = chunks.first() else {
        return Vec::new();
    };
    let mut acc = first.clone();
    let mut out = Vec::with_capacity(chunks.len());
    for (c, t) in chunks.iter().enumerate() {
        if c > 0 {
            acc.merge(t);
        }
        out.push(ConvergencePoint {
            encounters: bounds[c + 1],
            risk_ratio: acc.policies.iter().map(|p| p.nmac.ratio()).collect(),
            well_clear_ratio: acc.policies.iter().map(|p| p.lowc.ratio()).collect(),
        });
    }
    out
}

/// One policy on one shifted case's test protocol.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SuiteCell {
    /// The policy.
    pub policy: String,
    /// Successes over the protocol's episodes, with the Wilson interval.
    pub success: Rate,
    /// Against the first policy on the same episodes (absent for the first itself):
    /// episodes only this one failed, only the first failed, and McNemar's one-sided
    /// p-values of "this fails less" and "this fails more".
    pub vs_first: Option<PairedTest>,
}

/// McNemar's test between two policies on shared episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
pub struct PairedTest {
    /// Episodes only this policy failed.
    pub fails_alone: u64,
    /// Episodes only the other failed.
    pub other_fails_alone: u64,
    /// P-value of "this policy fails less often".
    pub p_better: f64,
    /// P-value of "this policy fails more often".
    pub p_worse: f64,
}

impl PairedTest {
    /// From two success vectors over the same episodes.
    pub fn of(this: &[bool], other: &[bool]) -> Self {
        let fails_alone = this.iter().zip(other).filter(|(a, b)| !**a && **b).count() as u64;
        let other_fails_alone = this.iter().zip(other).filter(|(a, b)| **a && !**b).count() as u64;
        PairedTest {
            fails_alone,
            other_fails_alone,
            p_better: mcnemar_one_sided(fails_alone, other_fails_alone),
            p_worse: mcnemar_one_sided(other_fails_alone, fails_alone),
        }
    }
}

/// One row of the suite's table: a shifted case (or the experiment unchanged).
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SuiteRow {
    /// The shift's name (`unchanged` for the experiment as it is).
    pub shift: String,
    /// The field it changes.
    pub field: String,
    /// How.
    pub apply: Option<crate::assess::suite::Apply>,
    /// The magnitude.
    pub magnitude: Option<f64>,
    /// Inside a training distribution.
    pub inside: bool,
    /// The overrides that make the case.
    pub overrides: Vec<String>,
    /// Each policy's result, in the assessment's order (the reference last).
    pub results: Vec<SuiteCell>,
}

/// A robustness suite's results.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SuiteReport {
    /// The suite file.
    pub file: String,
    /// Shifted cases flown.
    pub cases: usize,
    /// Of which outside every training distribution.
    pub outside: usize,
    /// What each case flew: its test protocol, or N seeded episodes of its reset
    /// distribution.
    pub episodes: String,
    /// The rows: the experiment unchanged, then each shift at each magnitude.
    pub rows: Vec<SuiteRow>,
}
