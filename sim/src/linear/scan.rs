//! The margin search on a frequency grid: where |L| crosses 1 and where the unwrapped phase
//! crosses −180° (mod 360°), each refined by bisection, and the disk margin's minimum.
//!
//! The scan needs, per grid point, which side of |L| = 1 the loop is on and the turn count
//! ⌊(φ + π)/2π⌋ of its unwrapped phase φ. Both are read without a transcendental function
//! wherever that gives the same answer as `atan2` and `hypot` would, bit for bit: the phase
//! is unwrapped by a whole number of turns r (φ = arg L + r·2π) that changes only where L
//! passes the negative real axis, so between two points in the same open half-plane less than
//! a quarter turn apart r stays, and so does the turn count, which is r itself while arg L is
//! away from ±π. |L|² decides the side away from 1. Only the points next to a crossing, or
//! where those tests cannot decide, pay for `atan2`/`hypot`; a test holds the result equal to
//! the scan that computes both at every point.

use std::f64::consts::{PI, TAU};

use super::{disk_alpha_sq, Margins, C64};

/// [`super::margins`] on the grid `ws`, with the loop at grid point i given by `at(i)` (the
/// same value as `l(ws[i])`, from factors computed once) and anywhere else by `l`.
pub(super) fn margins_on(
    ws: &[f64],
    at: impl Fn(usize) -> C64,
    l: impl Fn(f64) -> C64,
    disk: bool,
) -> Margins {
    let vals: Vec<C64> = (0..ws.len()).map(at).collect();
    let phase_at = |w: f64, near: f64| unwrap(l(w).arg(), near);
    let mut out = if disk {
        disk_margin_on(ws, &vals, &l)
    } else {
        Margins::with_disk(f64::NAN, None)
    };
    let Some(&first) = vals.first() else {
        return out;
    };
    let mut prev = Point::exact(first, None);
    for i in 1..vals.len() {
        let v = vals[i];
        let cur = if same_turn(prev.v, v) {
            Point {
                v,
                r: prev.r,
                arg: None,
                turn: prev.r + 0.0,
                side: side(v),
            }
        } else {
            Point::exact(v, Some(prev.phase()))
        };
        // gain crossover: |L| through 1
        if prev.side != cur.side && prev.side.is_finite() && cur.side.is_finite() {
            out.gain_crossovers += 1;
            let w = bisect(|w| above(l(w)), ws[i - 1], ws[i]);
            let phi = phase_at(w, prev.phase());
            let pm = (phi + PI).rem_euclid(2.0 * PI);
            let pm = if pm > PI { pm - 2.0 * PI } else { pm }.to_degrees();
            if out.phase_margin_deg.is_none_or(|m| pm < m) {
                out.phase_margin_deg = Some(pm);
                out.gain_crossover_rad_s = Some(w);
            }
        }
        // phase crossover: unwrapped phase through −180° (mod 360°)
        let (k0, k1) = (prev.turn, cur.turn);
        if k0 != k1 {
            let target = k0.max(k1) * 2.0 * PI - PI;
            let near = prev.phase();
            let w = bisect(|w| phase_at(w, near) - target, ws[i - 1], ws[i]);
            let gm = -20.0 * l(w).norm().log10();
            if out.gain_margin_db.is_none_or(|m| gm < m) {
                out.gain_margin_db = Some(gm);
                out.phase_crossover_rad_s = Some(w);
            }
        }
        prev = cur;
    }
    out
}

/// One grid point of the scan.
#[derive(Clone, Copy)]
struct Point {
    /// L there.
    v: C64,
    /// The whole turns added to arg L to unwrap it (an integer-valued float).
    r: f64,
    /// arg L, where it was computed.
    arg: Option<f64>,
    /// ⌊(φ + π)/2π⌋ of the unwrapped phase φ.
    turn: f64,
    /// The sign of ln|L| ([`above_one`]).
    side: f64,
}

impl Point {
    /// The point computed as [`unwrap`] does, next to the unwrapped phase `near` of the point
    /// before (none: the first point).
    fn exact(v: C64, near: Option<f64>) -> Point {
        let arg = v.arg();
        let near = near.unwrap_or(arg);
        let r = ((near - arg) / TAU).round();
        let a = arg + r * TAU;
        Point {
            v,
            r,
            arg: Some(arg),
            turn: ((a + PI) / (2.0 * PI)).floor(),
            side: above_one(v.norm()),
        }
    }

    /// The unwrapped phase, rad: the same float [`unwrap`] gives.
    fn phase(&self) -> f64 {
        self.arg.unwrap_or_else(|| self.v.arg()) + self.r * TAU
    }
}

/// Whether the unwrapping turn stays from `u` to `v` and the turn count of `v` is that turn:
/// both finite, in one open half-plane (upper, lower or right), less than a quarter turn
/// apart (so arg v − arg u is the angle between them and rounds to no turn), and arg v not
/// within 1e-6 rad of ±π (so ⌊(arg v + π)/2π⌋ is 0 whatever the rounding).
fn same_turn(u: C64, v: C64) -> bool {
    let finite = u.re.is_finite() && u.im.is_finite() && v.re.is_finite() && v.im.is_finite();
    let half =
        (u.im > 0.0 && v.im > 0.0) || (u.im < 0.0 && v.im < 0.0) || (u.re > 0.0 && v.re > 0.0);
    let interior = v.re > 0.0 || v.im.abs() > 1e-6 * v.re.abs();
    finite && half && interior && u.re * v.re + u.im * v.im > 0.0
}

/// [`above_one`] of |L|, from |L|² where that decides it (|L|² in the normal range and more
/// than 1e-9 from 1), from `hypot` otherwise.
fn side(v: C64) -> f64 {
    let ns = v.norm_sqr();
    if ns > 1e-290 && ns < 1e290 && (ns - 1.0).abs() > 1e-9 {
        if ns > 1.0 {
            1.0
        } else {
            -1.0
        }
    } else {
        above_one(v.norm())
    }
}

/// A value whose sign is that of |L| − 1 (what the gain crossover's bisection reads).
fn above(v: C64) -> f64 {
    let ns = v.norm_sqr();
    if ns > 1e-290 && ns < 1e290 && (ns - 1.0).abs() > 1e-9 {
        ns - 1.0
    } else {
        v.norm() - 1.0
    }
}

/// The disk margin on the grid `ws` (loop values `vals`), refined at the vertex of the
/// parabola (of α, in log ω) through the lowest grid point and its neighbours (one more
/// evaluation of `l`; the lower of the two is kept).
pub(super) fn disk_margin_on(ws: &[f64], vals: &[C64], l: impl Fn(f64) -> C64) -> Margins {
    let alpha: Vec<f64> = vals.iter().map(|&v| disk_alpha_sq(v)).collect();
    let Some(i) = (0..ws.len())
        .filter(|&i| !alpha[i].is_nan())
        .min_by(|&a, &b| alpha[a].total_cmp(&alpha[b]))
    else {
        return Margins::with_disk(f64::NAN, None);
    };
    let (mut a, mut w) = (alpha[i].sqrt(), ws[i]);
    if i > 0 && i + 1 < ws.len() {
        let (y0, y1, y2) = (alpha[i - 1].sqrt(), a, alpha[i + 1].sqrt());
        let (x0, x1, x2) = (ws[i - 1].ln(), ws[i].ln(), ws[i + 1].ln());
        let den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0);
        if den != 0.0 && y0.is_finite() && y2.is_finite() {
            let num = (x1 - x0).powi(2) * (y1 - y2) - (x1 - x2).powi(2) * (y1 - y0);
            let x = x1 - 0.5 * num / den;
            if x > x0 && x < x2 {
                let v = disk_alpha_sq(l(x.exp())).sqrt();
                if v < a {
                    (a, w) = (v, x.exp());
                }
            }
        }
    }
    Margins::with_disk(a, Some(w))
}

/// The sign of ln|L| from |L| without the logarithm: 1 for |L| ≥ 1, −1 below, NaN where
/// ln|L| is not finite (|L| = 0, ∞ or NaN).
pub(super) fn above_one(norm: f64) -> f64 {
    if !(norm > 0.0 && norm.is_finite()) {
        f64::NAN
    } else if norm >= 1.0 {
        1.0
    } else {
        -1.0
    }
}

/// `a` moved by whole turns to lie within half a turn of `near`.
pub(super) fn unwrap(a: f64, near: f64) -> f64 {
    a + ((near - a) / TAU).round() * TAU
}

/// Bisection (on the log scale) for a sign change of `f` in [lo, hi]: 80 halvings, or fewer
/// when an interval of adjacent floats has stopped changing (the rest would change nothing).
pub(super) fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let flo = f(lo);
    for _ in 0..80 {
        let mid = (lo * hi).sqrt();
        let (l2, h2) = if (f(mid) > 0.0) == (flo > 0.0) {
            (mid, hi)
        } else {
            (lo, mid)
        };
        if l2.to_bits() == lo.to_bits() && h2.to_bits() == hi.to_bits() {
            break;
        }
        (lo, hi) = (l2, h2);
    }
    (lo * hi).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linear::{log_grid, LinearModel};
    use crate::params::PlantParams;

    /// The scan as it was before the shortcuts: `atan2` and `hypot` at every grid point.
    fn margins_every_point(
        ws: &[f64],
        at: impl Fn(usize) -> C64,
        l: impl Fn(f64) -> C64,
    ) -> Margins {
        let n = ws.len();
        let (mut ph, mut turn, mut side) = (vec![], vec![], vec![]);
        let mut prev = 0.0;
        for i in 0..n {
            let v = at(i);
            let a = unwrap(v.arg(), if i == 0 { v.arg() } else { prev });
            prev = a;
            ph.push(a);
            turn.push(((a + PI) / (2.0 * PI)).floor());
            side.push(above_one(v.norm()));
        }
        let phase_at = |w: f64, near: f64| unwrap(l(w).arg(), near);
        let vals: Vec<C64> = (0..n).map(&at).collect();
        let mut out = disk_margin_on(ws, &vals, &l);
        for i in 1..n {
            if side[i - 1] != side[i] && side[i - 1].is_finite() && side[i].is_finite() {
                out.gain_crossovers += 1;
                let w = bisect(|w| l(w).norm() - 1.0, ws[i - 1], ws[i]);
                let pm = (phase_at(w, ph[i - 1]) + PI).rem_euclid(2.0 * PI);
                let pm = if pm > PI { pm - 2.0 * PI } else { pm }.to_degrees();
                if out.phase_margin_deg.is_none_or(|m| pm < m) {
                    out.phase_margin_deg = Some(pm);
                    out.gain_crossover_rad_s = Some(w);
                }
            }
            let (k0, k1) = (turn[i - 1], turn[i]);
            if k0 != k1 {
                let target = k0.max(k1) * 2.0 * PI - PI;
                let near = ph[i - 1];
                let w = bisect(|w| phase_at(w, near) - target, ws[i - 1], ws[i]);
                let gm = -20.0 * l(w).norm().log10();
                if out.gain_margin_db.is_none_or(|m| gm < m) {
                    out.gain_margin_db = Some(gm);
                    out.phase_crossover_rad_s = Some(w);
                }
            }
        }
        out
    }

    fn bits(m: &Margins) -> Vec<Option<u64>> {
        [
            m.gain_margin_db,
            m.phase_margin_deg,
            m.gain_crossover_rad_s,
            m.phase_crossover_rad_s,
            Some(m.disk_margin),
            m.disk_gain_margin_db,
            Some(m.disk_phase_margin_deg),
            m.disk_frequency_rad_s,
            Some(m.gain_crossovers as f64),
        ]
        .iter()
        .map(|v| v.map(f64::to_bits))
        .collect()
    }

    #[test]
    fn the_shortcuts_change_no_margin_bit() {
        // plants from light and stiff to heavy and soft, delays, gains from far inside to far
        // past the stability boundary, integral gains that wrap the phase more than once
        let mut crossings = 0;
        let mut loops = 0;
        for (mass, bulk, visc) in [
            (20.0, 2.1e8, 760.0),
            (25.0, 1.68e8, 380.0),
            (60.0, 1.2e8, 2000.0),
            (9.0, 4e8, 50.0),
        ] {
            let p = PlantParams {
                mass,
                bulk_modulus: bulk,
                ..PlantParams::default()
            };
            for (ts, delay) in [(1e-3, 0), (1e-3, 2), (2e-4, 5)] {
                let m = LinearModel::new(&p, visc, ts, delay);
                let nyq = PI / ts;
                for kp in [0.0, 1.0, 50.0, 585.0, 3585.0, 9000.0, 40000.0, 1e6] {
                    for ki in [0.0, 30.0, 1900.0, 20000.0, 1e6] {
                        let ws = log_grid(1e-3, 1e5);
                        let l = |w: f64| m.loop_continuous(C64::new(0.0, w), kp, ki);
                        let fast = margins_on(&ws, |i| l(ws[i]), l, true);
                        let every = margins_every_point(&ws, |i| l(ws[i]), l);
                        assert_eq!(bits(&fast), bits(&every), "continuous {kp} {ki}");
                        let ws = log_grid(1e-3, nyq * (1.0 - 1e-9));
                        let l = |w: f64| m.loop_sampled(w, kp, ki);
                        let fast = margins_on(&ws, |i| l(ws[i]), l, true);
                        let every = margins_every_point(&ws, |i| l(ws[i]), l);
                        assert_eq!(bits(&fast), bits(&every), "sampled {kp} {ki}");
                        crossings += usize::from(fast.gain_margin_db.is_some())
                            + usize::from(fast.phase_margin_deg.is_some());
                        loops += 1;
                    }
                }
            }
        }
        assert!(crossings > loops, "{crossings} crossings in {loops} loops");
    }

    #[test]
    fn loops_the_shortcuts_cannot_decide_take_the_exact_path() {
        // on the negative real axis, on the unit circle, zero, infinite and NaN values
        let ws: Vec<f64> = (0..64).map(|i| 1.0 + i as f64).collect();
        let cases: [&dyn Fn(f64) -> C64; 8] = [
            &|w| C64::new(-w / 8.0, 0.0),
            &|w| C64::new(-w / 8.0, 1e-300),
            &|w| C64::new(-w / 8.0, -1e-300),
            &|w| C64::from_polar(1.0, -w / 10.0),
            &|w| C64::new(if w > 30.0 { 0.0 } else { 2.0 }, 0.0),
            &|w| C64::new(if w > 30.0 { f64::INFINITY } else { -0.5 }, -1.0),
            &|w| {
                C64::new(
                    if (20.0..25.0).contains(&w) {
                        f64::NAN
                    } else {
                        3.0 - w / 9.0
                    },
                    1e-9,
                )
            },
            &|w| C64::from_polar(40.0 / w, -w / 7.0),
        ];
        for (k, l) in cases.iter().enumerate() {
            let fast = margins_on(&ws, |i| l(ws[i]), l, true);
            let every = margins_every_point(&ws, |i| l(ws[i]), l);
            assert_eq!(bits(&fast), bits(&every), "case {k}");
        }
    }
}
