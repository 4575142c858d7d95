//! The optimizers `tune` runs after its design, one function each. Each keeps the contract
//! of [`crate::search`]: deterministic given its costs, evaluates only through
//! [`Problem::batch`] (via [`ProblemRef`]), and stops on the budget and on a cancellation:
//! both reach the solver as the error of its cost function, which ends its run, and
//! [`finish`] tells a normal end (the budget) from a stop.

use argmin::core::{
    CostFunction, Error, Executor, IterState, Problem as Counted, Solver, State, TerminationReason,
    TerminationStatus, KV,
};
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::ParticleSwarm;
use argmin::solver::simulatedannealing::SimulatedAnnealing;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::problem::{BudgetReached, Problem, ProblemRef, Row, Stage};
use super::space::SearchSpace;
use crate::eval::rank;
use crate::experiment::search::{Halving, Optimizer};
use crate::seeds::{self, Stream};

/// Runs the experiment's optimizer on `problem` (after its design).
pub fn optimize(problem: &Problem<'_>, seed: u64) -> anyhow::Result<()> {
    match problem.experiment().config.search.optimizer {
        Optimizer::NelderMead => nelder_mead(problem, true),
        Optimizer::ParticleSwarm => particle_swarm(problem, seed),
        Optimizer::SimulatedAnnealing => annealing(problem, seed),
    }
}

/// After a solver's run: a spent budget is a normal end; a stop or any other error goes up.
fn finish(r: Result<(), Error>) -> anyhow::Result<()> {
    match r {
        Err(e) if e.is::<BudgetReached>() => Ok(()),
        r => r,
    }
}

/// Whether the search ended in the run just finished (its budget is spent).
fn spent(problem: &Problem<'_>) -> bool {
    problem.evaluated() >= problem.budget
}

type Simplex = NelderMead<Vec<f64>, f64>;
pub(super) type NmState = IterState<Vec<f64>, (), (), (), (), f64>;

/// Nelder-Mead whose first simplex is scored through the problem before argmin's `init`
/// (which cannot pass on an error of its cost function): vertex by vertex, one batch each as
/// argmin would, so a stop or a spent budget there ends the run with its error; `init` then
/// reads the costs back.
#[derive(Clone)]
pub(super) struct Started {
    nm: Simplex,
    vertices: Vec<Vec<f64>>,
}

impl Started {
    pub(super) fn new(u0: &[f64]) -> Result<Self, Error> {
        let vertices = simplex(u0, 0.1);
        Ok(Self {
            nm: NelderMead::new(vertices.clone()).with_sd_tolerance(1e-6)?,
            vertices,
        })
    }

    /// The first simplex.
    pub(super) fn vertices(&self) -> &[Vec<f64>] {
        &self.vertices
    }
}

/// The costs of the first simplex, already scored.
struct Scored(Vec<(Vec<f64>, f64)>);

impl argmin::core::CostFunction for Scored {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Vec<f64>) -> Result<f64, Error> {
        (self.0.iter().find(|(v, _)| v == p).map(|(_, c)| *c))
            .ok_or_else(|| anyhow::anyhow!("Nelder-Mead asked for a vertex it was not given"))
    }
}

impl<P: CostFunction<Param = Vec<f64>, Output = f64>> Solver<P, NmState> for Started {
    const NAME: &'static str = "Nelder-Mead method";

    fn init(
        &mut self,
        problem: &mut Counted<P>,
        state: NmState,
    ) -> Result<(NmState, Option<KV>), Error> {
        let mut scored = vec![];
        for v in &self.vertices {
            scored.push((v.clone(), problem.cost(v)?));
        }
        self.nm.init(&mut Counted::new(Scored(scored)), state)
    }

    fn next_iter(
        &mut self,
        problem: &mut Counted<P>,
        state: NmState,
    ) -> Result<(NmState, Option<KV>), Error> {
        self.nm.next_iter(problem, state)
    }

    fn terminate(&mut self, state: &NmState) -> TerminationStatus {
        <Simplex as Solver<P, NmState>>::terminate(&mut self.nm, state)
    }
}

/// Multi-start Nelder-Mead from the best distinct design points, feasible first; with
/// `ahead`, halving's rungs score their starts' candidates side by side.
pub(super) fn nelder_mead(problem: &Problem<'_>, ahead: bool) -> anyhow::Result<()> {
    let cfg = &problem.experiment().config.search;
    problem.set_stage(Stage::NelderMead);
    let mut order: Vec<(bool, f64, Vec<f64>)> = problem
        .rows()?
        .iter()
        .map(|r| (r.feasible, r.objective, unit(&problem.space, &r.values)))
        .collect();
    order.sort_by(|a, b| rank((a.0, a.1), (b.0, b.1)));
    order.dedup_by(|a, b| a.2 == b.2);
    let starts = order.into_iter().take(cfg.starts).map(|(_, _, u0)| u0);
    let h = cfg.halving.as_ref().unwrap_or(&NO_HALVING);
    halving(problem, starts.collect(), h, ahead)
}

/// Without halving every start runs to the end, one after the other: a single rung.
static NO_HALVING: Halving = Halving {
    after: Vec::new(),
    keep: Vec::new(),
};

/// One Nelder-Mead run from `u0` (a fresh simplex), to `[search] iterations`.
pub(super) fn nelder_mead_from(problem: &Problem<'_>, u0: Vec<f64>) -> anyhow::Result<()> {
    problem.set_stage(Stage::NelderMead);
    halving(problem, vec![u0], &NO_HALVING, true)
}

/// One Nelder-Mead start of a halving search: its solver (taken while it runs) and its state
/// (none before its first run).
pub(super) type Strand = (Option<Started>, Option<NmState>);

/// Whether a start whose state is `state` runs in a rung of `iterations`: not when it has
/// converged or is already that far (a rung at 0 iterations: `iterations = 0`).
pub(super) fn goes_on(state: &Option<NmState>, iterations: u64) -> bool {
    !state.as_ref().is_some_and(|s| {
        s.termination_status == TerminationStatus::Terminated(TerminationReason::SolverConverged)
            || s.get_iter() >= iterations
    })
}

/// The state a start runs a rung of `iterations` from: where it stopped (`before`), or
/// `fresh`.
pub(super) fn rung_state(before: Option<NmState>, fresh: NmState, iterations: u64) -> NmState {
    let mut s = before.unwrap_or(fresh);
    s.termination_status = TerminationStatus::NotTerminated;
    s.max_iters(iterations)
}

/// Nelder-Mead's starts raced by successive halving (`[search.halving]`): rung by rung, each
/// start still in runs on to the rung's iterations from where it stopped (its own simplex and
/// iteration count, so its path is the one it would take alone), then the `keep` with the
/// best vertex go on (ties: the earlier start). A start that has converged stays as it is.
/// With `ahead`, a rung's candidates are scored side by side before it runs
/// ([`super::ahead`]): the same rows, in fewer, larger batches.
fn halving(
    problem: &Problem<'_>,
    starts: Vec<Vec<f64>>,
    h: &Halving,
    ahead: bool,
) -> anyhow::Result<()> {
    let cfg = &problem.experiment().config.search;
    let mut runs: Vec<Strand> = vec![];
    for u0 in &starts {
        runs.push((Some(Started::new(u0)?), None));
    }
    let mut alive: Vec<usize> = (0..runs.len()).collect();
    let rungs = h.after.iter().zip(&h.keep).map(|(&a, &k)| (a, k));
    for (rung, keep) in rungs.chain([(cfg.iterations, 0)]) {
        let iterations = rung.min(cfg.iterations);
        if ahead {
            super::ahead::score_rung_ahead(problem, &runs, &alive, iterations)?;
        }
        let ran = run_rung(problem, &mut runs, &alive, iterations);
        problem.forget_ahead();
        if ran? {
            return Ok(());
        }
        let best = |i: &usize| {
            runs[*i]
                .1
                .as_ref()
                .map_or(f64::INFINITY, |s| s.get_best_cost())
        };
        alive.sort_by(|a, b| best(a).total_cmp(&best(b)));
        alive.truncate(keep.max(1));
    }
    Ok(())
}

/// Runs the starts `alive` of `runs` one after the other to `iterations`; true if the search
/// ended in the rung (its budget is spent).
fn run_rung(
    problem: &Problem<'_>,
    runs: &mut [Strand],
    alive: &[usize],
    iterations: u64,
) -> anyhow::Result<bool> {
    for &i in alive {
        let (solver, state) = &mut runs[i];
        if !goes_on(state, iterations) {
            continue;
        }
        let Some(nm) = solver.take() else {
            continue;
        };
        let before = state.take();
        let r = Executor::new(ProblemRef(problem), nm)
            .configure(|fresh| rung_state(before, fresh, iterations))
            .run();
        match r {
            Ok(done) => {
                *solver = Some(done.solver);
                *state = Some(done.state);
            }
            Err(e) => return finish(Err(e)).map(|()| true),
        }
        if spent(problem) {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Particle swarm over the whole cube (each generation is one batch).
fn particle_swarm(problem: &Problem<'_>, seed: u64) -> anyhow::Result<()> {
    let cfg = &problem.experiment().config.search;
    let d = problem.space.dim();
    problem.set_stage(Stage::ParticleSwarm);
    let solver = ParticleSwarm::new((vec![0.0; d], vec![1.0; d]), cfg.particles)
        .with_rng_generator(ChaCha8Rng::seed_from_u64(seed));
    let r = Executor::new(ProblemRef(problem), solver)
        .configure(|s| s.max_iters(cfg.iterations))
        .run()
        .map(|_| ());
    finish(r)
}

/// Simulated annealing from the best design point.
fn annealing(problem: &Problem<'_>, seed: u64) -> anyhow::Result<()> {
    let cfg = &problem.experiment().config.search;
    problem.set_stage(Stage::Annealing);
    let u0 = Row::best(&problem.rows()?)
        .map(|r| unit(&problem.space, &r.values))
        .unwrap_or_else(|| vec![0.5; problem.space.dim()]);
    let solver = SimulatedAnnealing::new_with_rng(
        1.0,
        ChaCha8Rng::seed_from_u64(seeds::seed(seed, Stream::Annealing)),
    )?;
    let r = Executor::new(ProblemRef(problem), solver)
        .configure(|s| s.param(u0).max_iters(cfg.iterations))
        .run()
        .map(|_| ());
    finish(r)
}

/// The unit-cube point of SI values (inverse of the decode mapping).
pub(super) fn unit(space: &SearchSpace, values: &[f64]) -> Vec<f64> {
    // bisection on each coordinate keeps this exact for linear and log scales alike
    (0..values.len())
        .map(|j| {
            let (mut lo, mut hi) = (0.0f64, 1.0f64);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                let mut u = vec![0.0; values.len()];
                u[j] = mid;
                if space.values(&u)[j] < values[j] {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        })
        .collect()
}

fn simplex(u0: &[f64], step: f64) -> Vec<Vec<f64>> {
    let mut s = vec![u0.to_vec()];
    for j in 0..u0.len() {
        let mut p = u0.to_vec();
        p[j] = if p[j] + step <= 1.0 {
            p[j] + step
        } else {
            p[j] - step
        };
        s.push(p);
    }
    s
}
