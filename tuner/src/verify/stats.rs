//! verify's intervals: the Wilson interval of a rate and the bootstrap interval of a quantile,
//! from the shared statistics ([`crate::stats`]).

use ehatune_objectives::Stats;
use rayon::prelude::*;

pub use crate::runfolder::verify::{Interval, Rate};
use crate::stats;

/// The Wilson score interval of `k` successes in `n` trials at confidence `conf`.
pub fn wilson(k: usize, n: usize, conf: f64) -> Rate {
    let (low, high) = stats::wilson(k, n, conf);
    Rate {
        count: k,
        n,
        rate: k as f64 / n.max(1) as f64,
        low,
        high,
    }
}

/// A quantile of `values` (the median for `pct` = 50, else the `pct`-th percentile as the
/// objective computes them) with a bootstrap percentile interval from `resamples` resamples
/// drawn from `seed`.
pub fn bootstrap_quantile(
    values: &[f64],
    pct: f64,
    conf: f64,
    resamples: usize,
    seed: u64,
) -> Interval {
    let q = |v: &[f64]| {
        let s = Stats::of(v, pct, 0.9);
        if pct == 50.0 {
            s.median
        } else {
            s.p
        }
    };
    // the resamples drawn in order, their quantiles in parallel, a chunk at a time
    let mut draws = stats::draws(values.len(), resamples, seed);
    let mut qs: Vec<f64> = Vec::with_capacity(resamples);
    loop {
        let chunk: Vec<Vec<usize>> = draws.by_ref().take(64).collect();
        if chunk.is_empty() {
            break;
        }
        qs.par_extend(chunk.into_par_iter().map(|idx| {
            let mut picked: Vec<f64> = idx.iter().map(|&i| values[i]).collect();
            selected_quantile(&mut picked, pct)
        }));
    }
    let (low, high) = stats::percentile_interval(qs, conf);
    Interval {
        value: q(values),
        low,
        high,
    }
}

/// [`Stats::of`]'s median (`pct` = 50) or `pct`-th percentile of `v`, found by selection
/// rather than a whole sort: the same order statistics in the same total order, so the same
/// number bit for bit. Reorders `v`.
fn selected_quantile(v: &mut [f64], pct: f64) -> f64 {
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    if pct == 50.0 {
        let (below, mid, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
        let mid = *mid;
        match below.iter().copied().max_by(f64::total_cmp) {
            Some(lower) if n.is_multiple_of(2) => 0.5 * (lower + mid),
            _ => mid,
        }
    } else {
        let rank = ((pct / 100.0) * n as f64).ceil().clamp(1.0, n as f64) as usize;
        *v.select_nth_unstable_by(rank - 1, f64::total_cmp).1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_selected_quantile_is_the_sorted_one_bit_for_bit() {
        // ties, infinities (the unsettled), signed zeros, odd and even lengths
        for n in [1, 2, 3, 4, 7, 10, 101, 256] {
            let v: Vec<f64> = (0..n)
                .map(|i| match (i * 37 + 11) % 9 {
                    0 => f64::INFINITY,
                    1 => -0.0,
                    2 => 0.0,
                    3 => 0.25,
                    k => (k as f64).sqrt() * (i % 5) as f64,
                })
                .collect();
            for pct in [50.0, 90.0, 10.0, 99.0, 100.0] {
                let s = Stats::of(&v, pct, 0.9);
                let want = if pct == 50.0 { s.median } else { s.p };
                let got = selected_quantile(&mut v.clone(), pct);
                assert_eq!(got.to_bits(), want.to_bits(), "n {n}, pct {pct}");
            }
        }
    }

    #[test]
    fn bootstrap_interval_covers_the_quantile_and_shrinks_with_n() {
        let u: Vec<f64> = (0..4000)
            .map(|i| ((i * 7919) % 4000) as f64 / 4000.0)
            .collect();
        let a = bootstrap_quantile(&u, 90.0, 0.95, 500, 1);
        assert!((a.value - 0.9).abs() < 1e-3 && a.low <= a.value && a.value <= a.high);
        let b = bootstrap_quantile(&u[..400], 90.0, 0.95, 500, 1);
        assert!(b.high - b.low > 2.0 * (a.high - a.low), "{a:?} {b:?}");
        assert_eq!(
            a,
            bootstrap_quantile(&u, 90.0, 0.95, 500, 1),
            "deterministic"
        );
    }
}
