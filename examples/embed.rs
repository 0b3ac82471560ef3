//! Embedding the controller in your own Rapier program: the world is built in code, the
//! controller gets the plant, costs, obstacles and noise through the library API, and returns
//! the control for the current state every step.
//!
//! Run with `cargo run --release --example embed`; with a file name after `--` it also writes
//! a Rerun recording of the loop there (`cargo run --release --example embed -- embed.rrd`,
//! then `rerun embed.rrd`).
//!
//! One import brings the controller's types and Rapier's, at the versions pathint is built
//! with: a program of this kind names only `pathint` in its Cargo.toml.

use pathint::prelude::*;

fn main() -> Result<()> {
    // Your simulation: one ball flying along x at 1 m/s, steered in y.
    let dt = 0.02;
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::ZERO;
    world.integration_parameters.dt = dt as Real;
    let ball = world.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(0.0, -5.0, 0.0))
            .linvel(Vector::new(1.0, 0.0, 0.0))
            .can_sleep(false)
            .build(),
    );

    // What the controller needs to know: the plant model, noise, costs and obstacles.
    let plant = PointMass::new(0.001, 1.0, ControlMode::Velocity, vec![1], [1.0, 0.0, 0.0])?;
    let noise = NoiseModel::new(DMatrix::identity(1, 1), 0.1)?; // nu = 1, lambda = 0.1
    let wall = |y0: f64, y1: f64| {
        Region::cuboid([1.0, 0.5 * (y0 + y1), 0.0], [0.001, 0.5 * (y1 - y0), 1.0])
    };
    let costs = Costs {
        terminal: Some(QuadraticCost {
            indices: vec![1],
            target: vec![0.0],
            weight: 1.0,
        }),
        hazards: Hazards {
            killing: vec![wall(-1000.0, -6.0), wall(-4.0, 6.0), wall(8.0, 1000.0)],
            ..Hazards::default()
        },
        ..Costs::default()
    };
    let problem = Problem::new(plant.clone(), noise.clone(), costs, dt, 2.0)?;
    // The adaptive sampler (the default); the control window is chosen from the problem
    // (Controller::window).
    let recording = std::env::args().nth(1).map(std::path::PathBuf::from);
    let settings = Settings::default()
        .with_samples(200)
        .with_seed(1)
        .with_paths(recording.is_some());
    let mut controller = Controller::new(problem, settings)?;
    let state_of = |world: &PhysicsWorld| {
        let body = &world.bodies[ball];
        let (p, v) = (body.translation(), body.linvel());
        PlantState {
            q: vec![p.x as f64, p.y as f64, p.z as f64],
            v: vec![v.x as f64, v.y as f64, v.z as f64],
        }
    };
    // The recorder draws the obstacles, the ball and each step's rollouts; dropped, it
    // writes what it was given.
    let mut recorder = match recording {
        Some(path) => Some(Recorder::for_controller(
            &controller,
            "embed",
            &state_of(&world),
            Sink::File(path),
            0,
        )?),
        None => None,
    };

    // The loop: read the state from your world, ask for the control, apply it, step.
    let mut rng = pathint::rand::rng();
    let mut cost = 0.0;
    let steps = 100;
    // As `pathint run` starts an episode: the start checked, the pre-start plan made.
    controller.begin(0, &state_of(&world))?;
    for k in 0..steps {
        let time = k as f64 * dt;
        let state = state_of(&world);
        let step = controller.step_at(&state, k)?;
        cost += noise.control_cost_rate(&step.estimate.control) * dt;
        if let Some(r) = &mut recorder {
            r.record_step(controller.problem(), k, &state, &step, cost)?;
        }
        let p = world.bodies[ball].translation();
        let u = step.estimate.control[0];
        // The plant's own noise; a real robot brings its own.
        let mut eps = [0.0];
        noise.sample(&mut rng, dt, &mut eps);
        world.bodies[ball].set_linvel(Vector::new(1.0, (u + eps[0]) as Real, 0.0), true);
        world.step();
        if k % 10 == 0 {
            println!(
                "t = {time:.2}  y = {:+.3}  u = {u:+.3}  J = {:.3}  ESS = {:.1}  alive = {:.2}",
                p.y, step.estimate.cost_to_go, step.estimate.ess, step.estimate.alive_fraction
            );
        }
    }
    if let Some(r) = &mut recorder {
        r.end_at(controller.problem(), &state_of(&world), steps, false)?;
    }
    let y = world.bodies[ball].translation().y;
    println!("final y = {y:+.3} (the wall's openings are (-6,-4) and (6,8) at x = 1)");
    Ok(())
}
