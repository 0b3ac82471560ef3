//! What the rollout benchmarks share: timing `rollout::sample` on a thread pool of its own.

use pathint::plant::{Plant, PlantState};
use pathint::problem::Problem;
use pathint::rng::{Purpose, StreamKey};
use pathint::rollout::{RolloutRequest, sample};
use pathint::sampler::Proposal;
use std::hint::black_box;
use std::time::Instant;

/// One configuration's timing: the median seconds of a call and the mean number of steps the
/// rollouts simulated (a dead rollout stops).
pub struct Timing {
    pub secs: f64,
    pub simulated: f64,
}

/// One sampling job (`samples` rollouts of `steps` steps from `start` under `proposal`) on a
/// pool of `threads` threads, timed call by call, so that a benchmark can interleave the
/// calls of the configurations it compares and they all see the same host load.
pub struct SampleTimer<'a, P: Plant> {
    problem: &'a Problem<P>,
    start: &'a PlantState,
    proposal: &'a Proposal,
    samples: usize,
    steps: usize,
    pool: rayon::ThreadPool,
}

impl<'a, P: Plant> SampleTimer<'a, P> {
    pub fn new(
        problem: &'a Problem<P>,
        start: &'a PlantState,
        proposal: &'a Proposal,
        samples: usize,
        steps: usize,
        threads: usize,
    ) -> Self {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        Self {
            problem,
            start,
            proposal,
            samples,
            steps,
            pool,
        }
    }

    /// One call with its own seed: its wall time in seconds and the number of steps its
    /// rollouts simulated.
    pub fn call(&self, seed: u64) -> (f64, usize) {
        self.pool.install(|| {
            let request = RolloutRequest {
                start: self.start,
                steps: self.steps,
                proposal: self.proposal,
                samples: self.samples,
                key: StreamKey {
                    seed,
                    purpose: Purpose::Rollout,
                    episode: 0,
                    step: 0,
                    index: 0,
                },
                kept_inputs: 1,
                keep_paths: false,
                keep_states: false,
            };
            let t0 = Instant::now();
            let rollouts = black_box(sample(self.problem, black_box(&request)));
            let secs = t0.elapsed().as_secs_f64();
            assert_eq!(rollouts.len(), self.samples);
            let simulated = rollouts
                .iter()
                .map(|r| r.death_step.map_or(self.steps, |k| k + 1))
                .sum();
            (secs, simulated)
        })
    }

    /// `warmup` untimed calls (seeds from 1 000 000 on).
    pub fn warm_up(&self, warmup: usize) {
        for w in 0..warmup {
            self.call(1_000_000 + w as u64);
        }
    }
}

/// Times `samples` rollouts of `steps` steps from `start` under `proposal` on `threads`
/// threads: `warmup` untimed calls, then `repeats` timed ones, each with its own seed.
#[allow(clippy::too_many_arguments)]
pub fn time_sample<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    proposal: &Proposal,
    samples: usize,
    steps: usize,
    threads: usize,
    warmup: usize,
    repeats: usize,
) -> Timing {
    let timer = SampleTimer::new(problem, start, proposal, samples, steps, threads);
    timer.warm_up(warmup);
    let runs: Vec<(f64, usize)> = (0..repeats).map(|r| timer.call(r as u64 + 1)).collect();
    Timing {
        secs: median(runs.iter().map(|r| r.0)),
        simulated: runs.iter().map(|r| r.1 as f64).sum::<f64>() / repeats as f64,
    }
}

/// The median of some numbers.
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    pathint::math::median(&values.into_iter().collect::<Vec<_>>())
}
