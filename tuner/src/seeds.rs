//! Every random stream a run draws from, named, and the one function that derives its seed
//! from the experiment's `seed` ([`seed`]). Two streams never share a seed by accident, and a
//! new stream is a variant here, never a constant in the code that uses it.
//!
//! The scenario sets are offset by multiples of the golden-ratio constant, the Monte Carlo of
//! `verify` by an XOR with the bytes of "verify^", the resamplings of racing and of the final
//! intervals by a SplitMix64 finaliser over (seed, row, stage). Until this module owned them,
//! the three interval streams of best.json were tagged `1 << 20`, `1 << 21` and `1 << 22` in a
//! field that keeps only the top byte, so all three were racing's stage-0 stream of their row
//! (a row's held-out interval and its paired difference resampled the same scenarios); they
//! now have tags of their own (253, 254, 255).

/// The golden-ratio constant of SplitMix64 (2⁶⁴/φ).
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// A random stream of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// The tuning scenarios (and the design, and the particle swarm): the experiment's seed.
    Tuning,
    /// The held-out scenarios that best.json scores the result on.
    Holdout,
    /// The fresh scenarios of the final re-ranking (`[search.rerank]`).
    Rerank,
    /// The Monte Carlo of `verify`: neither the tuning nor the held-out set.
    Verify,
    /// Simulated annealing's acceptance draws.
    Annealing,
    /// Simulated annealing's neighbourhood steps.
    AnnealingSteps,
    /// Racing's paired bootstrap of row `row` at racing stage `stage`.
    Race {
        /// The row raced.
        row: usize,
        /// The stage (0 = the first comparison).
        stage: usize,
    },
    /// The bootstrap interval of the held-out objective of best.json's controller `0` (the
    /// result) or `1..` (the baselines, in order).
    HoldoutInterval(usize),
    /// The paired bootstrap of the result minus baseline `i` (from 1) on the held-out set.
    HoldoutDifference(usize),
    /// The bootstrap interval of row `row`'s objective on the re-ranking scenarios.
    RerankInterval(usize),
    /// `verify`'s bootstrap of the `q`-th percentile of the settling time. Its base is the
    /// Monte Carlo's seed, not the experiment's (an XOR with `q`: with the experiment's seed
    /// as base, `Quantile(90)` would be `Annealing`'s).
    Quantile(u8),
    /// The encoder noise of the fit's parametric bootstrap: replicate `replicate`'s
    /// re-recording of fitted trace `trace`.
    FitBootstrap {
        /// The replicate (from 0).
        replicate: usize,
        /// The fitted trace, in `[fit] traces` order.
        trace: usize,
    },
}

/// SplitMix64's finaliser over (seed, row, stage).
fn mix(seed: u64, row: usize, stage: usize) -> u64 {
    let mut z = seed ^ (row as u64).wrapping_mul(GOLDEN) ^ ((stage as u64) << 56);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of `stream` for an experiment seeded `seed`.
pub fn seed(seed: u64, stream: Stream) -> u64 {
    match stream {
        Stream::Tuning => seed,
        Stream::Holdout => seed.wrapping_add(GOLDEN),
        Stream::Rerank => seed.wrapping_add(GOLDEN.wrapping_mul(2)),
        Stream::Verify => seed ^ 0x7665_7269_6679_5eed,
        Stream::Annealing => seed ^ 0x5A,
        Stream::AnnealingSteps => seed ^ 0x00A1_1EA1,
        Stream::Race { row, stage } => mix(seed, row, stage),
        // (tags past the racing stages: the stage takes the top byte of the mix)
        Stream::HoldoutInterval(i) => mix(seed, i, 253),
        Stream::HoldoutDifference(i) => mix(seed, i, 254),
        Stream::RerankInterval(row) => mix(seed, row, 255),
        Stream::Quantile(q) => seed ^ u64::from(q),
        Stream::FitBootstrap { replicate, trace } => mix(seed, (replicate << 16) | trace, 252),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streams of one seed are pairwise distinct, and each is a function of the seed.
    #[test]
    fn streams_are_distinct_and_deterministic() {
        let streams = [
            Stream::Tuning,
            Stream::Holdout,
            Stream::Rerank,
            Stream::Verify,
            Stream::Annealing,
            Stream::AnnealingSteps,
            Stream::Race { row: 0, stage: 0 },
            Stream::Race { row: 1, stage: 0 },
            Stream::Race { row: 0, stage: 1 },
            Stream::HoldoutInterval(0),
            Stream::HoldoutInterval(1),
            Stream::HoldoutDifference(1),
            Stream::RerankInterval(0),
            Stream::FitBootstrap {
                replicate: 0,
                trace: 0,
            },
            Stream::FitBootstrap {
                replicate: 0,
                trace: 1,
            },
            Stream::FitBootstrap {
                replicate: 1,
                trace: 0,
            },
        ];
        // (seed 0 is a fixed point of the SplitMix finaliser: its row-0, stage-0 race stream
        // is the tuning stream, which only a zero seed can meet)
        for s in [1, 7, 2026, u64::MAX] {
            let all: Vec<u64> = streams.iter().map(|&st| seed(s, st)).collect();
            let mut uniq = all.clone();
            uniq.sort_unstable();
            uniq.dedup();
            assert_eq!(uniq.len(), all.len(), "seed {s}");
            assert_eq!(all, streams.map(|st| seed(s, st)));
        }
        assert_ne!(seed(1, Stream::Verify), seed(2, Stream::Verify));
        // the quantile streams derive from verify's Monte Carlo seed, not the experiment's
        let mc = seed(2026, Stream::Verify);
        let q = [
            mc,
            seed(mc, Stream::Quantile(50)),
            seed(mc, Stream::Quantile(90)),
        ];
        assert!(q[0] != q[1] && q[1] != q[2] && q[0] != q[2]);
    }

    /// The values published runs were made with.
    #[test]
    fn the_derivations_are_the_published_ones() {
        assert_eq!(seed(2026, Stream::Holdout), 2026u64.wrapping_add(GOLDEN));
        assert_eq!(seed(2026, Stream::Verify), 2026 ^ 0x7665_7269_6679_5eed);
        assert_eq!(seed(7, Stream::AnnealingSteps), 7 ^ 0x00A1_1EA1);
    }
}
