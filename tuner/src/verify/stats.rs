//! verify's intervals: the Wilson interval of a rate and the bootstrap interval of a quantile,
//! from the shared statistics ([`crate::stats`]).

use ehatune_objectives::Stats;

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
    let mut buf = vec![0.0; values.len()];
    let qs: Vec<f64> = stats::draws(values.len(), resamples, seed)
        .map(|idx| {
            for (b, &i) in buf.iter_mut().zip(&idx) {
                *b = values[i];
            }
            q(&buf)
        })
        .collect();
    let (low, high) = stats::percentile_interval(qs, conf);
    Interval {
        value: q(values),
        low,
        high,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
