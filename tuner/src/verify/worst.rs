//! The worst-case search: a compass (pattern) search that maximises one episode's figure over
//! the continuous scenario keys, within their ranges, from a Monte Carlo scenario.
//!
//! From the start point u ∈ [0, 1]^d (each key's fraction of its range) it probes u ± h along
//! every axis (clamped to the box), all 2d probes of a round in parallel and compared in order,
//! moves to the best that improves, and halves h when none does, from h = ¼ down to 1/64 of
//! every range. Deterministic; a local search, so it starts from the worst Monte Carlo
//! scenarios (the global exploration), and reports how far it got beyond them.

/// A batch of points in [0, 1]^d → their values, in order.
pub type BatchFn<'a> = dyn Fn(&[Vec<f64>]) -> anyhow::Result<Vec<f64>> + 'a;

/// The best point found, its value and the number of evaluations, maximising `f` from `x0`
/// (whose value is `f0`).
pub fn compass_search(
    f: &BatchFn<'_>,
    x0: Vec<f64>,
    f0: f64,
) -> anyhow::Result<(Vec<f64>, f64, usize)> {
    let (mut x, mut fx) = (x0, f0);
    let mut h = 0.25;
    let mut evals = 0;
    while h >= 1.0 / 64.0 - 1e-12 && !x.is_empty() {
        let probes: Vec<Vec<f64>> = (0..x.len())
            .flat_map(|i| [-1.0, 1.0].map(|s| (i, s)))
            .map(|(i, s)| {
                let mut p = x.clone();
                p[i] = (p[i] + s * h).clamp(0.0, 1.0);
                p
            })
            .filter(|p| *p != x)
            .collect();
        let values = f(&probes)?;
        evals += probes.len();
        let best = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)));
        match best {
            Some((i, &v)) if v > fx => {
                x = probes[i].clone();
                fx = v;
            }
            _ => h /= 2.0,
        }
    }
    Ok((x, fx, evals))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_corner_of_a_monotone_function_and_an_interior_peak() {
        let f = |ps: &[Vec<f64>]| -> anyhow::Result<Vec<f64>> {
            Ok(ps.iter().map(|p| p[0] - p[1]).collect())
        };
        let (x, v, _) = compass_search(&f, vec![0.5, 0.5], 0.0).expect("search");
        assert_eq!(x, vec![1.0, 0.0]);
        assert_eq!(v, 1.0);
        let g = |ps: &[Vec<f64>]| -> anyhow::Result<Vec<f64>> {
            Ok(ps
                .iter()
                .map(|p| -((p[0] - 0.3).powi(2) + (p[1] - 0.8).powi(2)))
                .collect())
        };
        let (x, _, n) = compass_search(&g, vec![0.5, 0.5], -0.13).expect("search");
        assert!(
            (x[0] - 0.3).abs() <= 1.0 / 64.0 && (x[1] - 0.8).abs() <= 1.0 / 64.0,
            "{x:?}"
        );
        assert!(n < 200, "{n}");
    }
}
