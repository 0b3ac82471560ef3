//! Control-step time of the default (adaptive) sampler in closed loop, against the rollouts
//! per draw and the draw budget: the bundled double slit from `y = 0`, episodes of 100 steps.
//!
//! Run with `cargo bench --bench control_step`. Prints, per configuration, the median and
//! 90th percentile of the control step, the mean draws per step, the median ESS fraction,
//! and the survival and mean survivor cost of the episodes (seed 1).

use pathint::controller::Controller;
use pathint::episode::{median, run_episode};
use pathint::scenario::Scenario;

const EPISODES: usize = 10;

fn main() {
    let path = format!("{}/scenarios/double_slit.toml", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(&path).expect("the bundled scenario");
    let start = scenario.start_state(None);
    println!(
        "| samples | iterations | median step ms | p90 step ms | draws/step | median ESS | survival | survivor cost |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for samples in [100, 200, 400] {
        for iterations in [1, 4, 8] {
            let mut settings = scenario.settings.clone();
            settings.samples = samples;
            settings.adaptive.iterations = iterations;
            let problem = scenario.point_mass_problem().expect("problem");
            let mut controller = Controller::new(problem, settings).expect("settings");
            let reports: Vec<_> = (0..EPISODES)
                .map(|e| run_episode(&mut controller, &start, e as u64, None).expect("episode"))
                .collect();
            let mut steps: Vec<f64> = reports.iter().flat_map(|r| r.step_ms.clone()).collect();
            steps.sort_by(f64::total_cmp);
            let p90 = steps[(steps.len() * 9) / 10];
            let ess: Vec<f64> = reports.iter().flat_map(|r| r.ess.clone()).collect();
            let draws = reports.iter().map(|r| r.mean_draws).sum::<f64>() / EPISODES as f64;
            let survivors: Vec<f64> = reports
                .iter()
                .filter(|r| r.survived)
                .map(|r| r.cost)
                .collect();
            let cost = survivors.iter().sum::<f64>() / survivors.len().max(1) as f64;
            println!(
                "| {samples} | {iterations} | {:.2} | {p90:.2} | {draws:.2} | {:.2} | {:.2} | {cost:.3} |",
                median(&steps),
                median(&ess) / samples as f64,
                survivors.len() as f64 / EPISODES as f64,
            );
        }
    }
}
