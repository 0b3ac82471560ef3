//! Accuracy of the cost-to-go estimate against the sample count, for the three samplers, on the
//! paper's double slit (Kappen 2005, Fig. 2): `J(y, t = 0)` for y = -10..10 in steps of 0.5,
//! compared with the closed form.
//!
//! Samplers: `naive` (the uncontrolled diffusion), `nominal` (the open-loop control sequence of
//! the best Laplace mode at that y, no feedback) and `laplace` (the mixture of Laplace modes
//! with LQR feedback). The Laplace modes are found once per y.
//!
//! Run with `cargo bench --bench accuracy` (add `-- --quick` for seeds 1..=2 instead of 1..=5).

use pathint::estimator;
use pathint::exact::SlitProblem;
use pathint::laplace::{Laplace, LaplaceSettings, laplace};
use pathint::plant::{PlantState, PointMass};
use pathint::problem::Problem;
use pathint::rng::{Purpose, StreamKey};
use pathint::rollout::{RolloutRequest, sample};
use pathint::sampler::Proposal;
use pathint::scenario::Scenario;
use rayon::prelude::*;
use std::time::Instant;

const STEPS: usize = 100;
const LAMBDA: f64 = 0.1;
const SAMPLES: [usize; 5] = [10, 30, 100, 300, 1000];
const SAMPLERS: [&str; 3] = ["naive", "nominal", "laplace"];

fn grid() -> Vec<f64> {
    (0..=40).map(|i| -10.0 + 0.5 * i as f64).collect()
}

fn key(seed: u64) -> StreamKey {
    StreamKey {
        seed,
        purpose: Purpose::Rollout,
        episode: 0,
        step: 0,
        index: 0,
    }
}

/// Everything known at one start position.
struct Point {
    start: PlantState,
    exact: f64,
    laplace: Laplace,
    /// One proposal per entry of [`SAMPLERS`].
    proposals: [Proposal; 3],
}

/// `J` estimated from `samples` rollouts (infinite when every rollout died).
fn estimate_j(
    problem: &Problem<PointMass>,
    start: &PlantState,
    proposal: &Proposal,
    samples: usize,
    seed: u64,
) -> f64 {
    let request = RolloutRequest {
        start,
        steps: STEPS,
        proposal,
        samples,
        key: key(seed),
        kept_inputs: 1,
        keep_paths: false,
        keep_states: false,
    };
    let rollouts = sample(problem, &request);
    estimator::estimate(&rollouts, LAMBDA, &[0.0], 1).cost_to_go
}

/// The statistics of one (sampler, N).
struct Row {
    sampler: &'static str,
    samples: usize,
    /// Mean over seeds of the max over y of the finite errors (`None`: no finite estimate).
    mean_max: Option<f64>,
    /// Mean over seeds and y of the finite errors.
    mean_abs: Option<f64>,
    /// Estimates with every rollout dead.
    dead: usize,
    /// Estimates in all (grid points times seeds).
    total: usize,
}

fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

fn cell(x: Option<f64>) -> String {
    x.map_or_else(|| "-".to_string(), |v| format!("{v:.4}"))
}

fn main() {
    // `cargo bench` passes `--bench`; unknown arguments are ignored.
    let quick = std::env::args().any(|a| a == "--quick");
    let seeds: Vec<u64> = if quick {
        (1..=2).collect()
    } else {
        (1..=5).collect()
    };
    let t0 = Instant::now();

    let path = format!("{}/scenarios/double_slit.toml", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let problem = scenario.point_mass_problem().expect("problem");
    assert_eq!(problem.total_steps(), STEPS);
    let slit = SlitProblem::of(&scenario).expect("double_slit.toml has a closed form");
    let settings = LaplaceSettings::default();

    let ys = grid();
    let points: Vec<Point> = ys
        .iter()
        .enumerate()
        .map(|(i, &y)| {
            let t = Instant::now();
            let start = scenario.start_state(Some([0.0, y, 0.0]));
            let l = laplace(&problem, &start, STEPS, &[], &settings, key(1));
            eprintln!(
                "laplace {:>2}/{}: y = {y:>5.1}, {} modes, {:.2} s",
                i + 1,
                ys.len(),
                l.modes.len(),
                t.elapsed().as_secs_f64()
            );
            let nominal = l
                .modes
                .first()
                .map_or_else(Proposal::naive, |m| Proposal::nominal(m.controls.clone()));
            let guided = Proposal::laplace(&problem, &l);
            Point {
                exact: slit.cost_to_go(y, 0.0, 0.0),
                start,
                laplace: l,
                proposals: [Proposal::naive(), nominal, guided],
            }
        })
        .collect();
    let laplace_secs = t0.elapsed().as_secs_f64();
    let modeless = points.iter().filter(|p| p.laplace.modes.is_empty()).count();
    let laplace_max_error = points
        .iter()
        .map(|p| (p.laplace.cost_to_go - p.exact).abs())
        .fold(0.0, f64::max);

    let mut rows = Vec::new();
    for (s, &sampler) in SAMPLERS.iter().enumerate() {
        for &n in &SAMPLES {
            let t = Instant::now();
            let mut maxima = Vec::new();
            let mut errors = Vec::new();
            let mut dead = 0;
            for &seed in &seeds {
                let js: Vec<f64> = points
                    .par_iter()
                    .map(|p| estimate_j(&problem, &p.start, &p.proposals[s], n, seed))
                    .collect();
                let finite: Vec<f64> = js
                    .iter()
                    .zip(&points)
                    .filter(|(j, _)| j.is_finite())
                    .map(|(j, p)| (j - p.exact).abs())
                    .collect();
                dead += js.len() - finite.len();
                if let Some(m) = finite.iter().cloned().reduce(f64::max) {
                    maxima.push(m);
                }
                errors.extend(finite);
            }
            eprintln!(
                "sampled {sampler} N = {n}: {:.2} s",
                t.elapsed().as_secs_f64()
            );
            rows.push(Row {
                sampler,
                samples: n,
                mean_max: mean(&maxima),
                mean_abs: mean(&errors),
                dead,
                total: points.len() * seeds.len(),
            });
        }
    }
    let wall = t0.elapsed().as_secs_f64();

    println!(
        "pathint accuracy: double_slit.toml, J(y, t = 0) for y = {}..{} step 0.5 ({} points), \
         {STEPS} steps, seeds {}..={}, vs the closed form",
        ys[0],
        ys[ys.len() - 1],
        ys.len(),
        seeds[0],
        seeds[seeds.len() - 1]
    );
    println!(
        "max err = mean over seeds of max over y |J - J_exact|; mean err = mean over seeds and y; \
         dead estimates (every rollout killed, J = inf) are excluded from both"
    );
    println!("sampler      N   max err  mean err     dead");
    for r in &rows {
        println!(
            "{:<8} {:>5} {:>9} {:>9} {:>4}/{}",
            r.sampler,
            r.samples,
            cell(r.mean_max),
            cell(r.mean_abs),
            r.dead,
            r.total
        );
    }
    println!(
        "Laplace approximation: max over y |J_laplace - J_exact| = {laplace_max_error:.4}; \
         {modeless} of {} points without a mode (nominal/laplace fall back to naive there)",
        points.len()
    );
    println!("wall time: {wall:.1} s (Laplace modes {laplace_secs:.1} s)");
    let json_rows: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "sampler": r.sampler, "n": r.samples, "mean_max_abs_error": r.mean_max,
                "mean_abs_error": r.mean_abs, "dead": r.dead, "estimates": r.total,
            })
        })
        .collect();
    let out = serde_json::json!({
        "scenario": "double_slit", "steps": STEPS, "ys": ys, "seeds": seeds,
        "rows": json_rows, "laplace_max_abs_error": laplace_max_error,
        "points_without_modes": modeless, "wall_time_s": wall, "laplace_time_s": laplace_secs,
    });
    println!("JSON {out}");
}
