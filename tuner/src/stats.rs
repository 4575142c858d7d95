//! The statistics every report's intervals come from, in one place: the normal quantile, the
//! Wilson interval of a rate, bootstrap resampling of scenarios (the same draws for every
//! user, so paired comparisons resample the same scenarios) and the percentile interval of a
//! bootstrap distribution (one quantile rule: the nearest rank on `n − 1`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

/// The two-sided Student-t quantile of confidence `conf` on `dof` degrees of freedom (2.131
/// for 0.95 on 15): the Cornish-Fisher expansion of the t quantile in the normal one to
/// 1/ν³ (at 0.95: within 0.2 % for ν ≥ 5, 0.8 % low at ν = 3; the normal quantile for ν = ∞).
pub fn t_of(conf: f64, dof: usize) -> f64 {
    let z = z_of(conf);
    let n = dof.max(1) as f64;
    let (z3, z5, z7) = (z.powi(3), z.powi(5), z.powi(7));
    z + (z3 + z) / (4.0 * n)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * n * n)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * n * n * n)
}

/// The Wilson score interval `(low, high)` of `k` successes in `n` trials at confidence
/// `conf`. No success has a lower bound of exactly 0, all successes an upper bound of exactly 1
/// (the formula's rounding would otherwise leave 1e-19 there, and a zero tolerance would fail).
pub fn wilson(k: usize, n: usize, conf: f64) -> (f64, f64) {
    let nf = n.max(1) as f64;
    let p = k as f64 / nf;
    let z = z_of(conf);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * nf)) / (1.0 + z2 / nf);
    let half = z / (1.0 + z2 / nf) * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
    let low = if k == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let high = if k >= n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    (low, high)
}

/// `resamples` bootstrap draws of `n` indices (with replacement), from ChaCha8 of `seed`: the
/// same draws for the same arguments, so two quantities resampled with one seed are paired.
pub fn draws(n: usize, resamples: usize, seed: u64) -> impl Iterator<Item = Vec<usize>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..resamples).map(move |_| (0..n).map(|_| rng.gen_range(0..n)).collect())
}

/// The central `conf` interval of a bootstrap distribution `v`: its `(1 − conf)/2` and
/// `(1 + conf)/2` points by nearest rank (`v[round(q·(n − 1))]` of the sorted values); NaN for
/// an empty one.
pub fn percentile_interval(mut v: Vec<f64>, conf: f64) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    let tail = (1.0 - conf) / 2.0;
    (at(tail), at(1.0 - tail))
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
    fn t_matches_the_t_table() {
        // two-sided 95 % and 90 %, from the t table
        assert!((t_of(0.95, 3) / 3.182 - 1.0).abs() < 0.008);
        for (conf, dof, t) in [
            (0.95, 5, 2.571),
            (0.95, 15, 2.131),
            (0.95, 30, 2.042),
            (0.90, 15, 1.753),
        ] {
            let got = t_of(conf, dof);
            assert!(
                (got - t).abs() < 0.002 * t,
                "t({conf}, {dof}) = {got}, table {t}"
            );
        }
        assert!((t_of(0.95, 1_000_000) - z_of(0.95)).abs() < 1e-5);
    }

    #[test]
    fn wilson_matches_known_intervals() {
        // 0 of 100 at 95 %: [0, 3.70 %]; 10 of 100: [5.52 %, 17.4 %] (Wilson 1927 / Newcombe 1998)
        let (low, high) = wilson(0, 100, 0.95);
        assert_eq!(low, 0.0);
        assert!((high - 0.0370).abs() < 2e-4, "{high}");
        let (low, high) = wilson(10, 100, 0.95);
        assert!((low - 0.0552).abs() < 2e-4 && (high - 0.1744).abs() < 2e-4);
    }

    /// A regression: at k = 0 the formula leaves ≈ 5e-20 for about a quarter of the sample
    /// sizes (4096 among them), which failed a zero-tolerance rate with no events.
    #[test]
    fn no_event_has_a_lower_bound_of_exactly_zero() {
        for n in 1..5000 {
            assert_eq!(wilson(0, n, 0.95).0, 0.0, "n = {n}");
            assert_eq!(wilson(n, n, 0.95).1, 1.0, "n = {n}");
        }
    }

    #[test]
    fn percentile_intervals_take_the_nearest_ranks() {
        let v: Vec<f64> = (0..=100).rev().map(f64::from).collect();
        assert_eq!(percentile_interval(v, 0.95), (3.0, 98.0));
        assert!(percentile_interval(vec![], 0.95).0.is_nan());
    }

    #[test]
    fn draws_are_deterministic_and_in_range() {
        let a: Vec<Vec<usize>> = draws(7, 5, 3).collect();
        assert_eq!(a, draws(7, 5, 3).collect::<Vec<_>>());
        assert_ne!(a, draws(7, 5, 4).collect::<Vec<_>>());
        assert!(a.iter().flatten().all(|&i| i < 7) && a.iter().all(|d| d.len() == 7));
    }
}
