//! Rollout throughput of `pathint::rollout::sample` against bare Rapier stepping.
//!
//! Run with `cargo bench --bench rollouts` (add `-- --quick` for fewer repeats).

mod common;
use common::{Timing, time_sample};
use pathint::sampler::Proposal;
use pathint::scenario::Scenario;
use rapier3d::prelude::*;
use std::hint::black_box;
use std::time::Instant;

const N: usize = 1000;
const STEPS: usize = 100;
const BODIES: usize = 64;

fn median(xs: Vec<f64>) -> f64 {
    pathint::math::median(&xs)
}

fn bench_rollouts(file: &str, threads: usize, warmup: usize, repeats: usize) -> Timing {
    let path = format!("{}/scenarios/{file}", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let problem = scenario.point_mass_problem().expect("problem");
    assert_eq!(problem.total_steps(), STEPS, "{file}");
    let start = scenario.start_state(None);
    let proposal = Proposal::naive();
    time_sample(
        &problem, &start, &proposal, N, STEPS, threads, warmup, repeats,
    )
}

/// Bare Rapier: `BODIES` free bodies set up like the plant's, `STEPS` steps; median seconds.
fn bench_rapier(set_velocities: bool, warmup: usize, repeats: usize) -> f64 {
    let run = || {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters = pathint::plant::point_mass::integration_parameters(0.02);
        let props = MassProperties::new(Vector::ZERO, 1.0, Vector::splat(4e-7));
        let handles: Vec<RigidBodyHandle> = (0..BODIES)
            .map(|_| {
                world
                    .bodies
                    .insert(pathint::plant::point_mass::replica_body(props, 0.0))
            })
            .collect();
        let t0 = Instant::now();
        for k in 0..STEPS {
            if set_velocities {
                for (i, h) in handles.iter().enumerate() {
                    let vy = ((k * BODIES + i) % 7) as Real - 3.0;
                    world.bodies[*h].set_linvel(black_box(Vector::new(1.0, vy, 0.0)), true);
                }
            }
            world.step();
        }
        let secs = t0.elapsed().as_secs_f64();
        black_box(world.bodies[handles[0]].translation());
        secs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        for _ in 0..warmup {
            run();
        }
        median((0..repeats).map(|_| run()).collect())
    })
}

fn main() {
    // `cargo bench` passes `--bench`; unknown arguments are ignored.
    let quick = std::env::args().any(|a| a == "--quick");
    let (warmup, repeats) = if quick { (1, 5) } else { (3, 15) };
    let nominal = (N * STEPS) as f64;
    println!(
        "pathint rollouts: N = {N} rollouts x {STEPS} steps, naive proposal, kept_inputs 1, \
         no paths; median of {repeats} calls after {warmup} warm-ups (distinct seeds)"
    );
    println!(
        "headline rate = NOMINAL rollout-steps (N*steps = {nominal}) / median time; \
         'sim' columns count only steps simulated before death"
    );
    println!(
        "scenario        thr  median ms nom Mstep/s   us/step  sim steps sim Mstep/s us/simstp  speedup"
    );
    let mut json = Vec::new();
    let mut per_step_1t = Vec::new();
    for file in ["double_slit.toml", "free_diffusion.toml"] {
        let name = file.trim_end_matches(".toml");
        let mut secs_1t = 0.0;
        for threads in [1, 2] {
            let row = bench_rollouts(file, threads, warmup, repeats);
            if threads == 1 {
                secs_1t = row.secs;
                per_step_1t.push((
                    name,
                    row.secs / nominal * 1e6,
                    row.secs / row.simulated * 1e6,
                ));
            }
            let speedup = secs_1t / row.secs;
            println!(
                "{:<15} {:>3} {:>10.3} {:>11.3} {:>9.4} {:>10.0} {:>11.3} {:>9.4} {:>7.2}x",
                name,
                threads,
                row.secs * 1e3,
                nominal / row.secs / 1e6,
                row.secs / nominal * 1e6,
                row.simulated,
                row.simulated / row.secs / 1e6,
                row.secs / row.simulated * 1e6,
                speedup
            );
            json.push(serde_json::json!({
                "scenario": name, "threads": threads, "median_s": row.secs,
                "nominal_steps": nominal, "simulated_steps_mean": row.simulated,
                "us_per_nominal_step": row.secs / nominal * 1e6,
                "us_per_simulated_step": row.secs / row.simulated * 1e6,
                "speedup_vs_1_thread": speedup,
            }));
        }
    }
    let body_steps = (BODIES * STEPS) as f64;
    let bare_vel = bench_rapier(true, warmup, repeats) / body_steps * 1e6;
    let bare_step = bench_rapier(false, warmup, repeats) / body_steps * 1e6;
    println!("bare Rapier, {BODIES} bodies x {STEPS} steps, 1 thread, plant's settings:");
    println!("  set_linvel + world.step()   {bare_vel:>9.4} us/body-step");
    println!("  world.step() only           {bare_step:>9.4} us/body-step");
    for (name, us, sim) in &per_step_1t {
        println!(
            "figure of merit {name}: {us:.4} us/rollout-step (nominal, 1 thread) / \
             {bare_vel:.4} us/body-step (bare set_linvel+step) = {:.2} \
             (per simulated step: {:.2})",
            us / bare_vel,
            sim / bare_vel
        );
    }
    let merit: serde_json::Map<String, serde_json::Value> = per_step_1t
        .iter()
        .flat_map(|(name, us, sim)| {
            [
                (name.to_string(), (us / bare_vel).into()),
                (format!("{name}_simulated"), (sim / bare_vel).into()),
            ]
        })
        .collect();
    let out = serde_json::json!({
        "n": N, "steps": STEPS, "repeats": repeats, "warmup": warmup, "rows": json,
        "bare_us_per_body_step_set_linvel": bare_vel, "bare_us_per_body_step_step_only": bare_step,
        "figure_of_merit": merit,
    });
    println!("JSON {out}");
}
