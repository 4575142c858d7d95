//! Exact zero-order-hold discretisation of linear state-space blocks.

use nalgebra::DMatrix;

/// `x_{k+1} = Φ·x_k + Γ·w_k` for `ẋ = A·x + B·w` with `w` held over a step of `h` seconds.
///
/// Computed from the exponential of the augmented matrix `[[A, B], [0, 0]]·h`, which gives
/// `Φ = e^{Ah}` and `Γ = ∫₀ʰ e^{Aτ} dτ · B` in one go (Van Loan 1978).
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// A discretised block with `N` states and `M` inputs, stored as plain arrays for the hot loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discrete<const N: usize, const M: usize> {
    /// State transition Φ.
    pub phi: [[f64; N]; N],
    /// Input matrix Γ.
    pub gamma: [[f64; M]; N],
}

impl<const N: usize, const M: usize> Discrete<N, M> {
    /// Discretises `ẋ = A·x + B·w` at step `h`.
    pub fn new(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> Self {
        assert_eq!((a.nrows(), a.ncols(), b.nrows(), b.ncols()), (N, N, N, M));
        let (p, g) = zoh(a, b, h);
        let mut phi = [[0.0; N]; N];
        let mut gamma = [[0.0; M]; N];
        for i in 0..N {
            for j in 0..N {
                phi[i][j] = p[(i, j)];
            }
            for j in 0..M {
                gamma[i][j] = g[(i, j)];
            }
        }
        Self { phi, gamma }
    }

    /// `Φ·x + Γ·w`.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // row-by-column indexing reads as the matrix product
    pub fn apply(&self, x: &[f64; N], w: &[f64; M]) -> [f64; N] {
        let mut out = [0.0; N];
        for i in 0..N {
            let mut acc = 0.0;
            for j in 0..N {
                acc += self.phi[i][j] * x[j];
            }
            for j in 0..M {
                acc += self.gamma[i][j] * w[j];
            }
            out[i] = acc;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_lag_matches_closed_form() {
        // ẋ = −x/τ + u/τ, step of u = 1 from 0: x(h) = 1 − e^{−h/τ}
        let tau = 0.02;
        let a = DMatrix::from_row_slice(1, 1, &[-1.0 / tau]);
        let b = DMatrix::from_row_slice(1, 1, &[1.0 / tau]);
        let d = Discrete::<1, 1>::new(&a, &b, 1e-3);
        let x = d.apply(&[0.0], &[1.0]);
        assert!((x[0] - (1.0 - (-1e-3f64 / tau).exp())).abs() < 1e-14);
    }

    #[test]
    fn mass_with_viscous_damping_matches_closed_form() {
        // M v̇ = F − B v, ẋ = v; from rest under constant F
        let (m, bv, f, h) = (20.0, 760.0, 10.0, 5e-3);
        let a = DMatrix::from_row_slice(2, 2, &[-bv / m, 0.0, 1.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0 / m, 0.0]);
        let d = Discrete::<2, 1>::new(&a, &b, h);
        let s = d.apply(&[0.0, 0.0], &[f]);
        let k = bv / m;
        let v = f / bv * (1.0 - (-k * h).exp());
        let x = f / bv * (h - (1.0 - (-k * h).exp()) / k);
        assert!(
            (s[0] - v).abs() < 1e-15 && (s[1] - x).abs() < 1e-16,
            "{s:?}"
        );
    }
}
