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
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let run = |seed: u64| {
            let request = RolloutRequest {
                start,
                steps,
                proposal,
                samples,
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
                noise_free: false,
            };
            let t0 = Instant::now();
            let rollouts = black_box(sample(problem, black_box(&request)));
            let secs = t0.elapsed().as_secs_f64();
            assert_eq!(rollouts.len(), samples);
            let simulated: usize = rollouts
                .iter()
                .map(|r| r.death_step.map_or(steps, |k| k + 1))
                .sum();
            (secs, simulated as f64)
        };
        for w in 0..warmup {
            run(1_000_000 + w as u64);
        }
        let runs: Vec<(f64, f64)> = (0..repeats).map(|r| run(r as u64 + 1)).collect();
        Timing {
            secs: pathint::episode::median(&runs.iter().map(|r| r.0).collect::<Vec<_>>()),
            simulated: runs.iter().map(|r| r.1).sum::<f64>() / repeats as f64,
        }
    })
}
