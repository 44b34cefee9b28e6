//! The assessment's statistics: the ratio of two paired proportions with an interval that
//! holds at zero events, and McNemar's exact test on discordant pairs.

/// The 97.5 % standard normal quantile (two-sided 95 % intervals).
pub(crate) const Z_95: f64 = 1.959_963_984_540_054;

/// Paired binary outcomes of `n` encounters flown by a system and by its reference:
/// `both` had the event in both flights, `only_system` only with the system, `only_reference`
/// only with the reference.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
pub struct Paired {
    /// Encounters.
    pub n: u64,
    /// The event in both flights.
    pub both: u64,
    /// The event with the system only (induced).
    pub only_system: u64,
    /// The event with the reference only (resolved).
    pub only_reference: u64,
}

impl Paired {
    /// Adds one encounter's outcomes.
    pub fn add(&mut self, system: bool, reference: bool) {
        self.n += 1;
        match (system, reference) {
            (true, true) => self.both += 1,
            (true, false) => self.only_system += 1,
            (false, true) => self.only_reference += 1,
            (false, false) => {}
        }
    }

    /// Adds another tally's counts.
    pub fn merge(&mut self, o: &Paired) {
        self.n += o.n;
        self.both += o.both;
        self.only_system += o.only_system;
        self.only_reference += o.only_reference;
    }

    /// Events with the system.
    pub fn system(&self) -> u64 {
        self.both + self.only_system
    }

    /// Events with the reference.
    pub fn reference(&self) -> u64 {
        self.both + self.only_reference
    }

    /// The ratio P(event | system) / P(event | reference) with its 95 % interval.
    pub fn ratio(&self) -> Ratio {
        paired_ratio(self)
    }
}

/// A ratio estimate with its 95 % interval; `value` is `None` (JSON `null`) when the
/// reference had no event (the plain ratio is undefined), and `upper` is `None` when the
/// interval is unbounded above (the reference's events could be 0).
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct Ratio {
    /// Events with the system over events with the reference (the encounters are shared).
    pub value: Option<f64>,
    /// Lower end of the 95 % interval.
    pub lower: f64,
    /// Upper end of the 95 % interval (`None`: unbounded).
    pub upper: Option<f64>,
}

/// The ratio of two paired proportions, `p₁ / p₂` with `p₁ = (n₁₁ + n₁₂)/n` (the system's
/// event rate) and `p₂ = (n₁₁ + n₂₁)/n` (the reference's), with the 95 % hybrid Wilson
/// score interval of Bonett & Price (2006, "Confidence intervals for a ratio of binomial
/// proportions based on paired data", *Statistics in Medicine* 25(17):3039–3047), as R's
/// `statpsych::ci.ratio.prop.ps` computes it. With `f₁ = n₁₁ + n₁₂`, `f₂ = n₁₁ + n₂₁` and
/// `n* = n₁₁ + n₁₂ + n₂₁` (encounters where neither flight had the event do not enter):
/// `A = √((n₁₂ + n₂₁ + 2)/((f₁ + 1)(f₂ + 1)))`, `B_i = √((1 − (f_i + 1)/(n* + 2))/(f_i + 1))`,
/// `z' = z·A/(B₁ + B₂)`; each `f_i` of `n*` gets its Wilson limits `[l_i, u_i]` at `z'`, and
/// the interval is `[l₁/u₂, u₁/l₂]` (unbounded above when `l₂ = 0`). It holds at zero
/// events: no event in either flight gives `[0, ∞)`, nothing learnt.
pub fn paired_ratio(p: &Paired) -> Ratio {
    let (f1, f2) = (p.system() as f64, p.reference() as f64);
    let n_star = (p.both + p.only_system + p.only_reference) as f64;
    let value = (f2 > 0.0).then(|| f1 / f2);
    if n_star == 0.0 {
        return Ratio {
            value,
            lower: 0.0,
            upper: None,
        };
    }
    let discordant = (p.only_system + p.only_reference) as f64;
    let a = ((discordant + 2.0) / ((f1 + 1.0) * (f2 + 1.0))).sqrt();
    let b = |f: f64| ((1.0 - (f + 1.0) / (n_star + 2.0)) / (f + 1.0)).sqrt();
    let z = Z_95 * a / (b(f1) + b(f2));
    let wilson = |f: f64| {
        let root = z * (z * z + 4.0 * f * (1.0 - f / n_star)).max(0.0).sqrt();
        let den = 2.0 * (n_star + z * z);
        (
            ((2.0 * f + z * z - root) / den).max(0.0),
            (2.0 * f + z * z + root) / den,
        )
    };
    let ((l1, u1), (l2, u2)) = (wilson(f1), wilson(f2));
    Ratio {
        value,
        lower: l1 / u2,
        upper: (l2 > 0.0).then(|| u1 / l2),
    }
}

/// McNemar's exact test, one-sided: the probability, under "A and B fail equally often",
/// of A failing alone on at most `a_only` of the `a_only + b_only` discordant encounters —
/// `P(X ≤ a_only)`, `X ~ Binomial(a_only + b_only, ½)` (McNemar 1947, in its exact
/// conditional form). Small values say A fails less than B.
pub fn mcnemar_one_sided(a_only: u64, b_only: u64) -> f64 {
    let n = a_only + b_only;
    if n == 0 {
        return 1.0;
    }
    // log C(n, k) − n ln 2, summed in log space over k = 0..=a_only.
    let ln2 = std::f64::consts::LN_2;
    let mut log_c = 0.0f64;
    let mut terms = Vec::with_capacity(a_only as usize + 1);
    for k in 0..=a_only {
        if k > 0 {
            log_c += ((n - k + 1) as f64).ln() - (k as f64).ln();
        }
        terms.push(log_c - n as f64 * ln2);
    }
    let max = terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = terms.iter().map(|t| (t - max).exp()).sum();
    (max + sum.ln()).exp().min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paired(n: u64, both: u64, only_system: u64, only_reference: u64) -> Paired {
        Paired {
            n,
            both,
            only_system,
            only_reference,
        }
    }

    /// R's `statpsych::ci.ratio.prop.ps` on the same counts (its documented example first).
    #[test]
    fn the_paired_ratio_matches_bonett_price() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
        // n₁₁ = 6, n₁₂ = 26, n₂₁ = 4 (n₂₂ does not enter): 32 / 10 = 3.2, [1.766544, 5.796628].
        let r = paired_ratio(&paired(100, 6, 26, 4));
        assert!(close(r.value.unwrap(), 3.2));
        assert!(
            close(r.lower, 1.766_544) && close(r.upper.unwrap(), 5.796_628),
            "{r:?}"
        );
        // 3 with the system, 20 with the reference: 0.15, [0.052102, 0.431845].
        let r = paired_ratio(&paired(1000, 2, 1, 18));
        assert!(close(r.value.unwrap(), 0.15));
        assert!(
            close(r.lower, 0.052_102) && close(r.upper.unwrap(), 0.431_845),
            "{r:?}"
        );
        // 35 against 100 of 1,000 (computed by hand from the formula): [0.262773, 0.466182].
        let r = paired_ratio(&paired(1000, 30, 5, 70));
        assert!(
            close(r.lower, 0.262_773) && close(r.upper.unwrap(), 0.466_182),
            "{r:?}"
        );
    }

    #[test]
    fn zero_events_give_an_honest_interval() {
        // No event with the system, 20 with the reference: 0, [0, 0.192073].
        let r = paired_ratio(&paired(10_000, 0, 0, 20));
        assert_eq!(r.value, Some(0.0));
        assert_eq!(r.lower, 0.0);
        assert!((r.upper.unwrap() - 0.192_073).abs() < 1e-6, "{r:?}");
        // No event in either flight: undefined, [0, ∞).
        let r = paired_ratio(&paired(1_000_000, 0, 0, 0));
        assert_eq!((r.value, r.lower, r.upper), (None, 0.0, None));
        // Events with the system only: undefined ratio, bounded below above 1, unbounded
        // above.
        let r = paired_ratio(&paired(1_000, 0, 12, 0));
        assert_eq!(r.value, None);
        assert!(r.lower > 1.0 && r.upper.is_none(), "{r:?}");
    }

    #[test]
    fn tallies_count_and_merge() {
        let mut t = Paired::default();
        for (s, r) in [
            (true, true),
            (true, false),
            (false, true),
            (false, false),
            (false, true),
        ] {
            t.add(s, r);
        }
        assert_eq!(t, paired(5, 1, 1, 2));
        let mut u = t;
        u.merge(&t);
        assert_eq!(u, paired(10, 2, 2, 4));
        assert_eq!((u.system(), u.reference()), (4, 6));
    }

    #[test]
    fn mcnemar_matches_the_binomial_tail() {
        // 2 of 12 discordant pairs against A: P(X ≤ 2), X ~ Bin(12, ½) = (1 + 12 + 66)/4096.
        assert!((mcnemar_one_sided(2, 10) - 79.0 / 4096.0).abs() < 1e-15);
        // Balanced: P(X ≤ 5 | 10) = 638/1024.
        assert!((mcnemar_one_sided(5, 5) - 638.0 / 1024.0).abs() < 1e-14);
        // No discordant pair: no evidence either way.
        assert_eq!(mcnemar_one_sided(0, 0), 1.0);
        // 0 of 20: 2⁻²⁰.
        assert!((mcnemar_one_sided(0, 20) - 2f64.powi(-20)).abs() < 1e-20);
        // Large counts stay finite and in [0, 1].
        let p = mcnemar_one_sided(4_900, 5_100);
        assert!(p > 0.02 && p < 0.03, "{p}");
        assert_eq!(mcnemar_one_sided(10, 0), 1.0);
    }
}
