//! Variance-based sensitivity: first-order and total Sobol indices by Saltelli sampling.
//!
//! With A and B two N × d matrices of quasi-random points in [0, 1)^d (one Owen-scrambled Sobol
//! sequence of dimension 2d) and A_B^i = A with column i from B, f evaluated on A, B and every
//! A_B^i (N·(d+2) evaluations): S_i = mean(f(B)·(f(A_B^i) − f(A))) / V (Saltelli et al. 2010,
//! *Comput. Phys. Commun.* 181) and S_Ti = mean((f(A) − f(A_B^i))²) / (2V) (Jansen 1999), V the
//! variance of f over A and B. S_i is the share of the variance a parameter explains alone,
//! S_Ti with all its interactions; Σ S_i ≤ 1 ≤ Σ S_Ti up to sampling error.

/// The points to evaluate: A (N rows), B (N rows), then A_B^i for i = 0..d (N rows each).
pub fn points(d: usize, n: usize, seed: u32) -> Vec<Vec<f64>> {
    let q = |row: usize, dim: usize| f64::from(sobol_burley::sample(row as u32, dim as u32, seed));
    let a: Vec<Vec<f64>> = (0..n).map(|r| (0..d).map(|j| q(r, j)).collect()).collect();
    let b: Vec<Vec<f64>> = (0..n)
        .map(|r| (0..d).map(|j| q(r, d + j)).collect())
        .collect();
    let mut out = a.clone();
    out.extend(b.iter().cloned());
    for i in 0..d {
        out.extend(a.iter().zip(&b).map(|(ra, rb)| {
            let mut x = ra.clone();
            x[i] = rb[i];
            x
        }));
    }
    out
}

/// First-order and total indices from f at [`points`] (same order), for `d` parameters.
pub fn indices(f: &[f64], d: usize) -> (Vec<f64>, Vec<f64>) {
    let n = f.len() / (d + 2);
    let (fa, rest) = f.split_at(n);
    let (fb, fab) = rest.split_at(n);
    let all = &f[..2 * n];
    let mean = all.iter().sum::<f64>() / (2 * n) as f64;
    let var = all.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / (2 * n) as f64;
    if var <= 0.0 || !var.is_finite() {
        return (vec![0.0; d], vec![0.0; d]);
    }
    let first = (0..d)
        .map(|i| {
            let fi = &fab[i * n..(i + 1) * n];
            (0..n).map(|j| fb[j] * (fi[j] - fa[j])).sum::<f64>() / n as f64 / var
        })
        .collect();
    let total = (0..d)
        .map(|i| {
            let fi = &fab[i * n..(i + 1) * n];
            (0..n).map(|j| (fa[j] - fi[j]).powi(2)).sum::<f64>() / (2 * n) as f64 / var
        })
        .collect();
    (first, total)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Ishigami function (a = 7, b = 0.1) on [−π, π]³, whose indices are known in closed
    /// form: S = (0.3139, 0.4424, 0), S_T = (0.5576, 0.4424, 0.2437).
    #[test]
    fn ishigami_indices_are_recovered() {
        let pi = std::f64::consts::PI;
        let pts = points(3, 4096, 11);
        let f: Vec<f64> = pts
            .iter()
            .map(|u| {
                let x: Vec<f64> = u.iter().map(|v| -pi + 2.0 * pi * v).collect();
                x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin()
            })
            .collect();
        let (s, st) = indices(&f, 3);
        let want_s = [0.3139, 0.4424, 0.0];
        let want_st = [0.5576, 0.4424, 0.2437];
        for i in 0..3 {
            assert!(
                (s[i] - want_s[i]).abs() < 0.03,
                "S{i} = {} vs {}",
                s[i],
                want_s[i]
            );
            assert!(
                (st[i] - want_st[i]).abs() < 0.03,
                "ST{i} = {} vs {}",
                st[i],
                want_st[i]
            );
        }
        let sum: f64 = s.iter().sum();
        assert!((sum - 0.7563).abs() < 0.05, "Σ S = {sum}");
    }

    #[test]
    fn a_function_of_one_parameter_puts_everything_on_it() {
        let pts = points(3, 1024, 3);
        let f: Vec<f64> = pts.iter().map(|u| u[1] * u[1]).collect();
        let (s, st) = indices(&f, 3);
        assert!(
            (s[1] - 1.0).abs() < 0.03 && (st[1] - 1.0).abs() < 0.03,
            "{s:?} {st:?}"
        );
        assert!(s[0].abs() < 0.02 && st[0].abs() < 1e-12 && st[2].abs() < 1e-12);
    }
}
