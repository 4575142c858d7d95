//! Intervals: Wilson score intervals for rates, bootstrap percentile intervals for quantiles.

use ehatune_objectives::Stats;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use crate::runfolder::verify::{Interval, Rate};

/// The two-sided standard-normal quantile z of confidence `conf` (1.96 for 0.95): Acklam's
/// rational approximation of Φ⁻¹ (relative error < 1.2e-9).
pub fn z_of(conf: f64) -> f64 {
    let p = 1.0 - (1.0 - conf) / 2.0;
    let a = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    let b = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    let c = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    let d = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let pl = 0.02425;
    if p > 1.0 - pl {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5])
            / ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q
            / (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0)
    }
}

/// The Wilson score interval of `k` successes in `n` trials at confidence `conf`.
pub fn wilson(k: usize, n: usize, conf: f64) -> Rate {
    let nf = n.max(1) as f64;
    let p = k as f64 / nf;
    let z = z_of(conf);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * nf)) / (1.0 + z2 / nf);
    let half = z / (1.0 + z2 / nf) * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
    Rate {
        count: k,
        n,
        rate: p,
        low: (centre - half).max(0.0),
        high: (centre + half).min(1.0),
    }
}

/// A quantile of `values` (the median for `pct` = 50, else the `pct`-th percentile as the
/// objective computes them) with a bootstrap percentile interval from `resamples` resamples
/// drawn from ChaCha8 of `seed`.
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
    let value = q(values);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = values.len();
    let mut buf = vec![0.0; n];
    let mut qs: Vec<f64> = (0..resamples)
        .map(|_| {
            for b in buf.iter_mut() {
                *b = values[rng.gen_range(0..n)];
            }
            q(&buf)
        })
        .collect();
    qs.sort_by(f64::total_cmp);
    let at = |f: f64| qs[((f * resamples as f64) as usize).min(resamples - 1)];
    let tail = (1.0 - conf) / 2.0;
    Interval {
        value,
        low: at(tail),
        high: at(1.0 - tail),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_matches_the_normal_table() {
        assert!((z_of(0.95) - 1.959964).abs() < 1e-5);
        assert!((z_of(0.99) - 2.575829).abs() < 1e-5);
        assert!((z_of(0.9) - 1.644854).abs() < 1e-5);
    }

    #[test]
    fn wilson_matches_known_intervals() {
        // 0 of 100 at 95 %: [0, 3.70 %]; 10 of 100: [5.52 %, 17.4 %] (Wilson 1927 / Newcombe 1998)
        let r = wilson(0, 100, 0.95);
        assert_eq!(r.low, 0.0);
        assert!((r.high - 0.0370).abs() < 2e-4, "{r:?}");
        let r = wilson(10, 100, 0.95);
        assert!(
            (r.low - 0.0552).abs() < 2e-4 && (r.high - 0.1744).abs() < 2e-4,
            "{r:?}"
        );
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
