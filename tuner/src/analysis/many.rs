//! The margins of many controllers over the uncertain plant at once: one map over every
//! candidate's regions × plants, then the golden-section refinements of all of them stepped
//! together, one map per step. In an MPI run each map is one collective whatever the number
//! of candidates, and the refinement's probes are split across the ranks like the rest.

use ehatune_sim::linear::Margins;
use ehatune_sim::prelude::ControllerConfig;

use super::robust::{coordinates, key, RegionRobust, RobustMargins, Worst};
use super::MarginModel;
use crate::distribute::Dist;
use crate::experiment::uncertain::{PlantBox, PlantPoint};
use crate::experiment::Experiment;

/// A golden-section search along one edge of the box, for one margin of one region of one
/// candidate.
struct Search {
    cand: usize,
    region: usize,
    what: Which,
    edge: usize,
    /// The bracket, edge fractions.
    bracket: (f64, f64),
}

/// What a probe found: (the margin's order key, the margin), `None` where no valid plant is.
type Probe = Option<(f64, Option<f64>)>;

/// The margin a worst case reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Which {
    Gain,
    Phase,
    DiskGain,
    DiskPhase,
}

impl Which {
    const ALL: [Which; 4] = [Which::Gain, Which::Phase, Which::DiskGain, Which::DiskPhase];

    fn get(self, m: &Margins) -> Option<f64> {
        match self {
            Which::Gain => m.gain_margin_db,
            Which::Phase => m.phase_margin_deg,
            Which::DiskGain => m.disk_gain_margin_db,
            Which::DiskPhase => Some(m.disk_phase_margin_deg),
        }
    }

    /// Whether `None` is +∞ (a gain margin) rather than −∞ ([`key`]).
    fn gain(self) -> bool {
        matches!(self, Which::Gain | Which::DiskGain)
    }

    /// The order key of this margin of `m`, worst first.
    fn key(self, m: &Margins) -> f64 {
        key(self.get(m), self.gain())
    }

    /// The margins a probe of this quantity computes: the classical ones alone, or all of them
    /// with the stability verdict (an unstable loop's disk margin is 0, as on the grid).
    fn probe(
        self,
        model: MarginModel,
        lin: &ehatune_sim::linear::LinearModel,
        kp: f64,
        ki: f64,
    ) -> Margins {
        match self {
            Which::Gain | Which::Phase => model.classical(lin, kp, ki),
            Which::DiskGain | Which::DiskPhase => model.judged(lin, kp, ki),
        }
    }
}

/// [`super::robust::robust_margins`] of each of `ctrls`, in order.
pub fn robust_margins_many(
    dist: Dist<'_>,
    exp: &Experiment,
    ctrls: &[ControllerConfig],
    model: MarginModel,
) -> Vec<RobustMargins> {
    let bx = exp.plant_box();
    let np = bx.points.len();
    let gains: Vec<Vec<(f64, f64)>> = ctrls.iter().map(|c| c.regions()).collect();
    let models: Vec<_> = ctrls
        .iter()
        .map(|c| bx.models(c.sample_time, c.delay_samples))
        .collect();
    // every region of every candidate at every plant, as one map gathered in order
    let items: Vec<(usize, usize, usize)> = (0..ctrls.len())
        .flat_map(|c| (0..gains[c].len()).flat_map(move |r| (0..np).map(move |p| (c, r, p))))
        .collect();
    let all: Vec<Margins> = dist.map(items.len(), |k| {
        let (c, r, p) = items[k];
        model.judged(&models[c][p], gains[c][r].0, gains[c][r].1)
    });
    let mut offsets = vec![0];
    for g in &gains {
        offsets.push(offsets.last().copied().unwrap_or(0) + g.len() * np);
    }
    let grid = |c: usize, r: usize| &all[offsets[c] + r * np..offsets[c] + (r + 1) * np];
    let searches = dips(bx, &gains, &grid);
    // the plant of a search at edge fraction t (inside a box whose corners are valid plants;
    // where it is not, none)
    let plant = |s: &Search, t: f64| -> Option<PlantPoint> {
        let e = &bx.edges[s.edge];
        let mut vals = bx.points[e.points[0]].values.clone().unwrap_or_default();
        vals[e.axis] = bx.lerp(e.axis, t);
        PlantBox::plant_at(exp, &bx.parameters, &vals).ok()
    };
    let probe = |s: &Search, t: f64| -> Probe {
        let p = plant(s, t)?;
        let ctrl = &ctrls[s.cand];
        let (kp, ki) = gains[s.cand][s.region];
        let lin = p.model(ctrl.sample_time, ctrl.delay_samples);
        let m = s.what.get(&s.what.probe(model, &lin, kp, ki));
        Some((key(m, s.what.gain()), m))
    };
    let brackets: Vec<(f64, f64)> = searches.iter().map(|s| s.bracket).collect();
    let found = golden_all(
        &brackets,
        |asks| dist.map(asks.len(), |q| probe(&searches[asks[q].0], asks[q].1)),
        |p| p.map_or(f64::INFINITY, |p| p.0),
    );
    let mut evaluated = vec![np; ctrls.len()];
    let mut regions: Vec<Vec<RegionRobust>> = gains.iter().map(|_| vec![]).collect();
    for (c, g) in gains.iter().enumerate() {
        for (r, &(kp, ki)) in g.iter().enumerate() {
            let ms = grid(c, r);
            let mut worst = |what: Which| -> Worst {
                let gain = what.gain();
                let mut best = (what.get(&ms[0]), &bx.points[0]);
                for (m, p) in ms.iter().zip(&bx.points) {
                    if what.key(m) < key(best.0, gain) {
                        best = (what.get(m), p);
                    }
                }
                let mut refined: Option<(Option<f64>, PlantPoint)> = None;
                let mine = searches.iter().zip(&found);
                for (s, (p, t, n)) in
                    mine.filter(|(s, _)| (s.cand, s.region, s.what) == (c, r, what))
                {
                    evaluated[c] += n;
                    let better = refined
                        .as_ref()
                        .map_or(key(best.0, gain), |r| key(r.0, gain));
                    if let Some((k, m)) = p {
                        if *k < better {
                            if let Some(pt) = plant(s, *t) {
                                refined = Some((*m, pt));
                            }
                        }
                    }
                }
                let (value, at) = match &refined {
                    Some((m, p)) if key(*m, gain) < key(best.0, gain) => (*m, p),
                    _ => (best.0, best.1),
                };
                Worst {
                    value,
                    at: coordinates(bx, at),
                }
            };
            let worsts = Which::ALL.map(&mut worst);
            regions[c].push(RegionRobust::of_grid(bx, ms, kp, ki, worsts));
        }
    }
    regions
        .into_iter()
        .zip(evaluated)
        .map(|(regions, plants_evaluated)| RobustMargins {
            margin_model: model,
            parameters: bx.parameters.clone(),
            plants_evaluated,
            regions,
        })
        .collect()
}

/// The edges along which a margin of a candidate's region dips inside (lower at an interior
/// point than at both its neighbours): each a search, bracketed by those neighbours.
fn dips<'a>(
    bx: &PlantBox,
    gains: &[Vec<(f64, f64)>],
    grid: &impl Fn(usize, usize) -> &'a [Margins],
) -> Vec<Search> {
    let mut searches = vec![];
    for (c, g) in gains.iter().enumerate() {
        for r in 0..g.len() {
            for what in Which::ALL {
                let ms = grid(c, r);
                for (edge, e) in bx.edges.iter().enumerate() {
                    let v: Vec<f64> = e.points.iter().map(|&i| what.key(&ms[i])).collect();
                    if let Some(k) = (1..4).find(|&k| v[k] < v[k - 1] && v[k] < v[k + 1]) {
                        let bracket = ((k - 1) as f64 / 4.0, (k + 1) as f64 / 4.0);
                        searches.push(Search {
                            cand: c,
                            region: r,
                            what,
                            edge,
                            bracket,
                        });
                    }
                }
            }
        }
    }
    searches
}

/// Golden-section searches for the minimum of a probe's score on t ∈ [a, b] (edge fractions)
/// of each bracket, to 1 % of the edge, stepped together: `eval` scores the probes asked of
/// one step (search index, t) in one call. Per search: the lowest probe, its t, and the
/// number of probes (the same as one search after another would give).
pub(super) fn golden_all<P: Copy>(
    brackets: &[(f64, f64)],
    mut eval: impl FnMut(&[(usize, f64)]) -> Vec<P>,
    score: impl Fn(&P) -> f64,
) -> Vec<(P, f64, usize)> {
    struct State<P> {
        a: f64,
        b: f64,
        c: f64,
        d: f64,
        pc: P,
        pd: P,
        n: usize,
    }
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let asks: Vec<(usize, f64)> = brackets
        .iter()
        .enumerate()
        .flat_map(|(i, &(a, b))| [(i, b - r * (b - a)), (i, a + r * (b - a))])
        .collect();
    let got = eval(&asks);
    let mut st: Vec<State<P>> = brackets
        .iter()
        .enumerate()
        .map(|(i, &(a, b))| State {
            a,
            b,
            c: asks[2 * i].1,
            d: asks[2 * i + 1].1,
            pc: got[2 * i],
            pd: got[2 * i + 1],
            n: 2,
        })
        .collect();
    loop {
        // (search, t, whether the probe is the new c)
        let mut asks = vec![];
        let mut new_c = vec![];
        for (i, s) in st.iter_mut().enumerate() {
            if s.b - s.a <= 0.01 {
                continue;
            }
            if score(&s.pc) < score(&s.pd) {
                s.b = s.d;
                s.d = s.c;
                s.pd = s.pc;
                s.c = s.b - r * (s.b - s.a);
                asks.push((i, s.c));
                new_c.push(true);
            } else {
                s.a = s.c;
                s.c = s.d;
                s.pc = s.pd;
                s.d = s.a + r * (s.b - s.a);
                asks.push((i, s.d));
                new_c.push(false);
            }
            s.n += 1;
        }
        if asks.is_empty() {
            break;
        }
        let got = eval(&asks);
        for ((&(i, _), c), p) in asks.iter().zip(new_c).zip(got) {
            if c {
                st[i].pc = p;
            } else {
                st[i].pd = p;
            }
        }
    }
    st.into_iter()
        .map(|s| {
            if score(&s.pc) < score(&s.pd) {
                (s.pc, s.c, s.n)
            } else {
                (s.pd, s.d, s.n)
            }
        })
        .collect()
}
