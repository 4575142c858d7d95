//! Evaluation across processes (the ranks of an MPI job), single-program style.
//!
//! Under `mpirun -n P ehatune tune ...` (a build with `--features mpi`) every rank runs the
//! same command on the same experiment: it draws the same scenarios and its optimizer
//! proposes the same candidates, because every one is deterministic given the objectives.
//! Only the episodes are split: in a split operation each call of [`Dist::map`] (which
//! `eval::episodes` and the fit's trace replays go through) has rank `r` evaluate items
//! `⌊r·n/P⌋..⌊(r+1)·n/P⌋` on its own threads, and an all-gather hands every rank all `n`
//! results in index order. So every rank holds the numbers a single process would have
//! computed, byte for byte, for any P; rank 0 alone writes the run folder and prints.
//! Anything a rank decides on its own (a Ctrl-C) is first made rank 0's decision for all
//! ([`Dist::rank0_flag`]), so the ranks never part ways.
//!
//! This module knows nothing of MPI: a binding implements [`Collective`] (the `mpi` feature of
//! the command line does) and wraps it in a [`Group`]; every operation is handed a [`Dist`]
//! (in its [`crate::context::Context`]) that says whether its work is split, and nothing
//! here is process-wide state.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use ehatune_objectives::EpisodeMetrics;
use rayon::prelude::*;

/// The collective operations a process group provides.
pub trait Collective: Send + Sync {
    /// This process's rank, 0 to `size − 1`.
    fn rank(&self) -> usize;
    /// The number of processes.
    fn size(&self) -> usize;
    /// Every rank's block, concatenated in rank order, on every rank (blocks may differ in
    /// length).
    fn all_gather(&self, block: &[f64]) -> Vec<f64>;
    /// Rank 0's vector on every rank (the others' argument is ignored).
    fn broadcast(&self, v: Vec<f64>) -> Vec<f64>;
}

/// A process group and what it has done: whether a split section failed on this rank, and the
/// traffic of its gathers.
pub struct Group {
    collective: Box<dyn Collective>,
    failed: AtomicBool,
    gathers: AtomicU64,
    gathered_bytes: AtomicU64,
    gather_ns: AtomicU64,
}

impl Group {
    /// The group of `collective`, or `None` for a group of one (then everything is local).
    pub fn new(collective: Box<dyn Collective>) -> Option<Self> {
        (collective.size() > 1).then(|| Self {
            collective,
            failed: AtomicBool::new(false),
            gathers: AtomicU64::new(0),
            gathered_bytes: AtomicU64::new(0),
            gather_ns: AtomicU64::new(0),
        })
    }

    /// This process's rank.
    pub fn rank(&self) -> usize {
        self.collective.rank()
    }

    /// The number of processes.
    pub fn size(&self) -> usize {
        self.collective.size()
    }

    /// Whether a split section of this process ended in an error (then the job must be
    /// aborted: the other ranks may be waiting for this one in a collective).
    pub fn section_failed(&self) -> bool {
        self.failed.load(Ordering::SeqCst)
    }

    /// What the gathers moved so far: (gathers, bytes received by this rank, seconds in them).
    pub fn traffic(&self) -> (u64, u64, f64) {
        (
            self.gathers.load(Ordering::Relaxed),
            self.gathered_bytes.load(Ordering::Relaxed),
            self.gather_ns.load(Ordering::Relaxed) as f64 * 1e-9,
        )
    }
}

/// Where an operation's independent work runs: on this process's threads, or split across
/// the ranks of a [`Group`]. Every rank of a split operation must make the same calls in the
/// same order; work handed to [`Dist::map`]'s closure is local by construction (the closure
/// gets no `Dist`), so nothing nested in it can start a collective.
#[derive(Clone, Copy)]
pub struct Dist<'g> {
    group: Option<&'g Group>,
    split: bool,
}

impl std::fmt::Debug for Dist<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Dist {{ rank: {}, size: {}, split: {} }}",
            self.rank(),
            self.size(),
            self.split
        )
    }
}

impl<'g> Dist<'g> {
    /// Everything on this process.
    pub const LOCAL: Dist<'static> = Dist {
        group: None,
        split: false,
    };

    /// The work of [`Dist::map`] split across `group` (local without one).
    pub fn split(group: Option<&'g Group>) -> Self {
        Self {
            group,
            split: group.is_some(),
        }
    }

    /// The same process, its work kept local (rank 0's report and export after a run).
    pub fn alone(self) -> Self {
        Self {
            split: false,
            ..self
        }
    }

    /// This process's rank (0 without a group).
    pub fn rank(&self) -> usize {
        self.group.map_or(0, Group::rank)
    }

    /// The number of processes (1 without a group).
    pub fn size(&self) -> usize {
        self.group.map_or(1, Group::size)
    }

    /// Whether this process is a rank other than 0: it computes its share and writes nothing.
    pub fn is_worker(&self) -> bool {
        self.rank() != 0
    }

    /// Whether [`Dist::map`] splits its work across ranks (their collectives then come in
    /// the same order on every rank).
    pub fn splits(&self) -> bool {
        self.active().is_some()
    }

    fn active(&self) -> Option<&'g Group> {
        self.group.filter(|_| self.split)
    }

    /// Runs a fallible section of split work: an error leaving it is recorded in the group
    /// ([`Group::section_failed`]), since the other ranks may still be waiting for this one.
    pub fn section<T>(&self, f: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<T> {
        let r = f();
        if let (Err(_), Some(g)) = (&r, self.active()) {
            g.failed.store(true, Ordering::SeqCst);
        }
        r
    }

    /// `f(0..n)` in index order: on this process's threads, or split across the ranks (rank
    /// `r` computes items `⌊r·n/P⌋..⌊(r+1)·n/P⌋`, an all-gather hands every rank all `n`).
    pub fn map<T: Wire + Send>(&self, n: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
        let Some(g) = self.active() else {
            return (0..n).into_par_iter().map(f).collect();
        };
        let (lo, hi) = share(n, g.rank(), g.size());
        let mine: Vec<T> = (lo..hi).into_par_iter().map(f).collect();
        let mut block = Vec::new();
        for t in &mine {
            t.put(&mut block);
        }
        let t0 = std::time::Instant::now();
        let all = g.collective.all_gather(&block);
        g.gather_ns
            .fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
        g.gathers.fetch_add(1, Ordering::Relaxed);
        g.gathered_bytes
            .fetch_add(all.len() as u64 * 8, Ordering::Relaxed);
        let mut it = all.into_iter();
        let out: Vec<T> = (0..n).map_while(|_| T::take(&mut it)).collect();
        assert!(
            out.len() == n && it.next().is_none(),
            "rank {}: the gathered results do not decode ({} of {n})",
            g.rank(),
            out.len()
        );
        out
    }

    /// Rank 0's `flag` on every rank (when split; else `flag`).
    pub fn rank0_flag(&self, flag: bool) -> bool {
        match self.active() {
            Some(g) => {
                g.collective
                    .broadcast(vec![f64::from(u8::from(flag))])
                    .first()
                    == Some(&1.0)
            }
            None => flag,
        }
    }

    /// Rank 0's values on every rank (when split; else `v`).
    pub fn from_rank0<T: Wire>(&self, v: Vec<T>) -> Vec<T> {
        let Some(g) = self.active() else {
            return v;
        };
        let mut block = vec![v.len() as f64];
        for t in &v {
            t.put(&mut block);
        }
        let mut it = g.collective.broadcast(block).into_iter();
        let n = it.next().unwrap_or(0.0) as usize;
        (0..n).map_while(|_| T::take(&mut it)).collect()
    }
}

/// Items `lo..hi` of `n` that `rank` of `size` computes.
pub fn share(n: usize, rank: usize, size: usize) -> (usize, usize) {
    let at = |r: usize| (r as u128 * n as u128 / size.max(1) as u128) as usize;
    (at(rank), at(rank + 1))
}

/// A value that travels between ranks as `f64`s, exactly (bit for bit: NaN, infinities and
/// signed zeros included).
pub trait Wire: Sized {
    /// Appends the value.
    fn put(&self, out: &mut Vec<f64>);
    /// Reads one back.
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self>;
}

impl Wire for f64 {
    fn put(&self, out: &mut Vec<f64>) {
        out.push(*self);
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        it.next()
    }
}

impl Wire for bool {
    fn put(&self, out: &mut Vec<f64>) {
        out.push(f64::from(u8::from(*self)));
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        it.next().map(|x| x != 0.0)
    }
}

impl Wire for u32 {
    fn put(&self, out: &mut Vec<f64>) {
        out.push(f64::from(*self));
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        it.next().map(|x| x as u32)
    }
}

impl Wire for usize {
    fn put(&self, out: &mut Vec<f64>) {
        out.push(*self as f64);
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        it.next().map(|x| x as usize)
    }
}

impl<A: Wire, B: Wire> Wire for (A, B) {
    fn put(&self, out: &mut Vec<f64>) {
        self.0.put(out);
        self.1.put(out);
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        Some((A::take(it)?, B::take(it)?))
    }
}

impl<T: Wire> Wire for Option<T> {
    fn put(&self, out: &mut Vec<f64>) {
        match self {
            None => out.push(0.0),
            Some(t) => {
                out.push(1.0);
                t.put(out);
            }
        }
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        match it.next()? {
            0.0 => Some(None),
            _ => T::take(it).map(Some),
        }
    }
}

impl<T: Wire> Wire for Vec<T> {
    fn put(&self, out: &mut Vec<f64>) {
        out.push(self.len() as f64);
        for t in self {
            t.put(out);
        }
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        let n = it.next()? as usize;
        (0..n).map(|_| T::take(it)).collect()
    }
}

impl Wire for String {
    fn put(&self, out: &mut Vec<f64>) {
        self.as_bytes()
            .iter()
            .map(|&b| u32::from(b))
            .collect::<Vec<_>>()
            .put(out);
    }
    fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
        let b: Vec<u32> = Vec::take(it)?;
        String::from_utf8(b.into_iter().map(|x| x as u8).collect()).ok()
    }
}

/// A struct's fields in order, both ways.
#[macro_export]
#[doc(hidden)]
macro_rules! wire_struct {
    ($t:ty { $($f:ident),* $(,)? }) => {
        impl $crate::distribute::Wire for $t {
            fn put(&self, out: &mut Vec<f64>) {
                $( $crate::distribute::Wire::put(&self.$f, out); )*
            }
            fn take(it: &mut impl Iterator<Item = f64>) -> Option<Self> {
                Some(Self { $( $f: $crate::distribute::Wire::take(it)?, )* })
            }
        }
    };
}

wire_struct!(EpisodeMetrics {
    rise_time_s,
    settling_time_s,
    overshoot_pct,
    final_error_m,
    mean_abs_error_tail_m,
    max_abs_error_tail_m,
    iae_m_s,
    itae_m_s2,
    control_effort_v2_s,
    peak_u_v,
    saturation_fraction,
    peak_dp_pa,
    recovery_times_s,
    recovery_time_s,
    limit_cycle,
    limit_cycle_amplitude_m,
    limit_cycle_period_s,
    reversals,
    diverged,
});

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: Wire + PartialEq + std::fmt::Debug>(v: T) {
        let mut b = vec![];
        v.put(&mut b);
        let mut it = b.into_iter();
        let back = T::take(&mut it).expect("decodes");
        assert_eq!(format!("{back:?}"), format!("{v:?}"));
        assert!(it.next().is_none());
    }

    #[test]
    fn values_cross_bit_for_bit_and_shares_cover_every_item_once() {
        round_trip(vec![Some(1.5), None, Some(-0.0), Some(f64::INFINITY)]);
        round_trip("rank ±".to_owned());
        let m = EpisodeMetrics {
            rise_time_s: None,
            settling_time_s: Some(0.1 + 0.2),
            overshoot_pct: f64::NAN,
            final_error_m: -1e-6,
            mean_abs_error_tail_m: 0.0,
            max_abs_error_tail_m: 2e-6,
            iae_m_s: 1e-3,
            itae_m_s2: 1e-4,
            control_effort_v2_s: 3.0,
            peak_u_v: 10.0,
            saturation_fraction: 0.25,
            peak_dp_pa: 1e6,
            recovery_times_s: vec![None, Some(3.0)],
            recovery_time_s: None,
            limit_cycle: true,
            limit_cycle_amplitude_m: 4e-6,
            limit_cycle_period_s: Some(0.5),
            reversals: 7,
            diverged: false,
        };
        let mut b = vec![];
        m.put(&mut b);
        let back = EpisodeMetrics::take(&mut b.into_iter()).expect("decodes");
        assert_eq!(
            back.settling_time_s.map(f64::to_bits),
            m.settling_time_s.map(f64::to_bits)
        );
        assert!(back.overshoot_pct.is_nan());
        assert_eq!(back.recovery_times_s, m.recovery_times_s);
        assert_eq!((back.reversals, back.limit_cycle), (7, true));
        for n in [0, 1, 5, 4096] {
            for size in 1..6 {
                let mut next = 0;
                for r in 0..size {
                    let (lo, hi) = share(n, r, size);
                    assert_eq!(lo, next);
                    next = hi;
                }
                assert_eq!(next, n);
            }
        }
        // without a group, map is the local parallel map
        assert_eq!(
            Dist::LOCAL.map(5, |i| i as f64 * 2.0),
            vec![0.0, 2.0, 4.0, 6.0, 8.0]
        );
    }
}
