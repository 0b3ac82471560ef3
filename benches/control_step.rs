//! Control-step time of the default (adaptive) sampler in closed loop.
//!
//! Run with `cargo bench --bench control_step`. Two tables:
//! - the bundled scenarios of the main job, the arm reaches and the obstacle reaches, each as
//!   bundled (defaults), `EPISODES` episodes of seed 1, once as bundled (every step does the
//!   work its settings ask; reproducible) and once under `realtime` (every step keeps its
//!   deadline, `dt`, on the wall clock, and the plant holds the last control while a late
//!   one is computed): the median, 90th and 99th percentile and largest control step (the
//!   pre-start plan apart: its median and largest), the steps over the deadline, the late
//!   controls, the steps whose last draw was abandoned at the deadline (and, of them, those
//!   with no estimate), the median ESS, and the episodes that survived and, for a reach, ended within
//!   2 cm;
//! - the bundled double slit from `y = 0` against the rollouts per draw and the draw budget:
//!   median and p90 step, mean draws per step, median ESS fraction, survival and mean survivor
//!   cost.
//!
//! `-- --scenarios` runs the first table alone, `-- --slit` the second; `--realtime` keeps
//! the first table's realtime rows only. `-- --push` runs the pushing task alone (see
//! `push_table`).

use pathint::controller::Controller;
use pathint::episode::{EpisodeReport, run_episode};
use pathint::math::median;
use pathint::plant::Plant;
use pathint::problem::Problem;
use pathint::scenario::{ProblemTask, Scenario};
use pathint::timing::StepTimes;

const EPISODES: usize = 10;

/// The scenarios of the first table.
const SCENARIOS: [&str; 6] = [
    "double_slit.toml",
    "arm_reach.toml",
    "panda_reach.toml",
    "arm_reach_around_obstacle.toml",
    "panda_around_box.toml",
    "ur5_past_ball.toml",
];

/// `EPISODES` episodes of a scenario from its start, as bundled.
struct Episodes;

impl ProblemTask for Episodes {
    type Output = Vec<EpisodeReport>;
    fn run<P: Plant>(
        self,
        scenario: &Scenario,
        problem: Problem<P>,
    ) -> pathint::error::Result<Self::Output> {
        let base = scenario.start_state(None);
        let seed = scenario.settings.seed;
        let mut controller = Controller::new(problem, scenario.settings.clone())?;
        (0..EPISODES)
            .map(|e| {
                let start = scenario.episode_start(&base, seed, e as u64)?;
                run_episode(&mut controller, &start, e as u64, None)
            })
            .collect()
    }
}

fn scenario_table(modes: &[bool]) {
    println!(
        "| scenario | mode | median ms | p90 | p99 | max | warmup median / max | misses (deadline) | late | abandoned (no estimate) | median ESS | survived | within 2 cm |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for name in SCENARIOS {
        for &realtime in modes {
            let path = format!("{}/scenarios/{name}", env!("CARGO_MANIFEST_DIR"));
            let mut scenario = Scenario::load(&path).expect("a bundled scenario");
            scenario.settings.realtime = realtime;
            let reports = scenario.with_problem(Episodes).expect("episodes");
            let deadline = scenario.settings.deadline_ms(scenario.dt);
            let steps: Vec<f64> = reports.iter().flat_map(|r| r.step_ms.clone()).collect();
            let warmups: Vec<f64> = reports.iter().map(|r| r.warmup_ms).collect();
            let ess: Vec<f64> = reports.iter().flat_map(|r| r.ess.clone()).collect();
            let t = StepTimes::of(&steps, deadline);
            let survived = reports.iter().filter(|r| r.survived).count();
            let late: usize = reports.iter().map(|r| r.late_controls).sum();
            let abandoned: usize = reports.iter().map(|r| r.abandoned_steps).sum();
            let unestimated: usize = reports.iter().map(|r| r.unestimated_steps).sum();
            let reached = reports
                .iter()
                .filter(|r| r.survived && r.reach_error.is_some_and(|d| d < 0.02))
                .count();
            let reach = if reports.iter().any(|r| r.reach_error.is_some()) {
                format!("{reached}/{EPISODES}")
            } else {
                "-".to_string()
            };
            println!(
                "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} / {:.0} | {} ({deadline} ms) | {late} | {abandoned} ({unestimated}) | {:.0} | {survived}/{EPISODES} | {reach} |",
                if realtime { "realtime" } else { "as bundled" },
                t.median_step_ms,
                t.p90_step_ms,
                t.p99_step_ms,
                t.max_step_ms,
                median(&warmups),
                warmups.iter().copied().fold(0.0, f64::max),
                t.deadline_misses,
                median(&ess),
            );
        }
    }
}

/// The pushing task: `EPISODES` episodes of cylinder_push from their random starts (the
/// episode's stream), with its sampler and with `nominal` on the same plant noise: the step
/// times, how many ended within 0.3 m, the median final distance and the median time to 5 cm.
fn push_table() {
    println!(
        "| sampler | median ms | p90 | p99 | max | median ESS | within 0.3 m | median final distance (cm) | median time to 5 cm (s) |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let path = format!(
        "{}/scenarios/cylinder_push.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    for sampler in [None, Some("nominal")] {
        let mut scenario = Scenario::load(&path).expect("the bundled scenario");
        if let Some(name) = sampler {
            scenario.settings.sampler = pathint::sampler::SamplerKind::parse(name).unwrap();
        }
        let reports = scenario.with_problem(Episodes).expect("episodes");
        let deadline = scenario.settings.deadline_ms(scenario.dt);
        let steps: Vec<f64> = reports.iter().flat_map(|r| r.step_ms.clone()).collect();
        let ess: Vec<f64> = reports.iter().flat_map(|r| r.ess.clone()).collect();
        let t = StepTimes::of(&steps, deadline);
        let errors: Vec<f64> = reports
            .iter()
            .map(|r| r.object_error.unwrap_or(f64::INFINITY))
            .collect();
        let settle: Vec<f64> = reports
            .iter()
            .map(|r| r.object_settle_time.flatten().unwrap_or(f64::INFINITY))
            .collect();
        let within = errors.iter().filter(|d| **d <= 0.3).count();
        println!(
            "| {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | {within}/{EPISODES} | {:.2} | {:.2} |",
            scenario.settings.sampler.name(),
            t.median_step_ms,
            t.p90_step_ms,
            t.p99_step_ms,
            t.max_step_ms,
            median(&ess),
            100.0 * median(&errors),
            median(&settle),
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let only = |flag: &str| args.iter().any(|a| a == flag);
    if only("--push") {
        push_table();
        return;
    }
    if !only("--slit") {
        scenario_table(if only("--realtime") {
            &[true]
        } else {
            &[false, true]
        });
        println!();
    }
    if !only("--scenarios") {
        slit_table();
    }
}

fn slit_table() {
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
