//! Pushing tasks a user might write, drawn at random (ranges and seeds below), each run with
//! the default sampler and with `nominal` on the same plant noise (the same seed and episodes).
//! The default must not be worse: over all the paired episodes, neither its settle time (from
//! when the object stayed within 5 cm to the end) nor its final distance is larger by more than two standard errors of the
//! paired difference, and it places at least as many objects within 0.3 m.

mod common;
use common::{json, pathint};
use pathint::episode::mean_and_std_error;
use pathint::math::median;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One drawn task: its scenario text and what was drawn, for the table.
struct Task {
    text: String,
    summary: String,
}

/// A pushing task: a force-driven upright cylinder (radius 0.15-0.3 m, 0.5-2 kg, damping
/// 2-6/s) and one object (a cylinder or a box of 0.15-0.3 m, 0.5-2 kg, damping 2-6/s), on a
/// surface of friction 0.01-0.3; the pusher starts on a ring of 0.6-1.2 m about the goal (the
/// origin), the object on one of 1.5-2.5 m; force noise `nu` 0.1-1 N^2 s with `lambda = 6e-4`
/// (cylinder_push's); the costs: the pusher drawn behind the object (at the object's radius
/// from its centre) and the object to the goal, each of weight 0.5 (the bundled
/// cylinder_push weighs its object 5, to resolve its placement to about 1.5 cm); 32
/// rollouts over 1 s, at most two draws a step, `duration` seconds of 0.02 s steps. `free`:
/// the object is free (it can tip and roll) and stands on a floor a millimetre below the
/// pusher's base (which the floor, an obstacle, would kill).
fn draw(rng: &mut ChaCha8Rng, duration: f64, free: bool) -> Task {
    let pusher_radius = rng.random_range(0.15..0.3);
    let pusher_mass = rng.random_range(0.5..2.0);
    let pusher_damping = rng.random_range(2.0..6.0);
    let friction = rng.random_range(0.01..0.3);
    let size = rng.random_range(0.15..0.3);
    let boxed = rng.random_bool(0.5);
    let solid = if boxed {
        format!(
            "shape = \"box\"\nhalf_extents = [{size}, {}, 0.1]\n",
            rng.random_range(0.5..1.0) * size
        )
    } else {
        format!("shape = \"cylinder\"\nradius = {size}\nhalf_height = 0.1\n")
    };
    let mass = rng.random_range(0.5..2.0);
    let damping = rng.random_range(2.0..6.0);
    let pusher_ring = rng.random_range(0.6..1.2);
    let ring = rng.random_range(1.5..2.5);
    let nu = rng.random_range(0.1..1.0);
    let r = 6e-4 / nu;
    let (motion, floor) = if free {
        (
            "motion = \"free\"\nheight = -0.001\n",
            "[[obstacle]]\nshape = \"box\"\ncenter = [0.0, 0.0, -0.601]\n\
             half_extents = [10.0, 10.0, 0.5]\n",
        )
    } else {
        ("", "")
    };
    let text = format!(
        "name = \"drawn_push\"\n\
         [plant]\ntype = \"point_mass\"\nradius = {pusher_radius}\nhalf_height = 0.1\n\
         mass = {pusher_mass}\ncontrol = \"force\"\nactuated = [\"x\", \"y\"]\n\
         damping = {pusher_damping}\nfriction = {friction}\nstart = {{ ring = {pusher_ring} }}\n\
         [[object]]\nname = \"cart\"\n{solid}mass = {mass}\nfriction = {friction}\n\
         damping = {damping}\n{motion}start = {{ ring = {ring} }}\n{floor}\
         [noise]\nnu = {nu}\nR = {r}\n\
         [task]\nduration = {duration}\ndt = 0.02\nrunning_cost = [\n\
         {{ type = \"behind\", object = \"cart\", target = [0.0, 0.0], offset = {size}, weight = 0.5 }},\n\
         {{ type = \"object\", object = \"cart\", target = [0.0, 0.0], weight = 0.5 }},\n]\n\
         [controller]\nsamples = 32\nhorizon = 1.0\niterations = 2\nseed = 1\n"
    );
    let summary = format!(
        "pusher r {pusher_radius:.2} m {pusher_mass:.2} d {pusher_damping:.1}; {}{} {size:.2} \
         m {mass:.2} d {damping:.1}; friction {friction:.2}; rings {pusher_ring:.2}/{ring:.2}; \
         nu {nu:.2}",
        if free { "free " } else { "" },
        if boxed { "box" } else { "cylinder" }
    );
    Task { text, summary }
}

/// One episode's outcome: final distance (m) and settle time (s; the duration when it did not
/// end within 5 cm).
#[derive(Clone, Copy)]
struct Outcome {
    error: f64,
    settle: f64,
}

/// `task` (the `index`th of the study of `seed`) run with `sampler`.
fn run(
    task: &Task,
    (seed, index): (u64, usize),
    sampler: &str,
    episodes: usize,
    duration: f64,
) -> Vec<Outcome> {
    // Studies run side by side in one test process: each task's file is its own.
    let path = std::env::temp_dir().join(format!(
        "pathint_push_study_{}_{seed}_{index}_{sampler}.toml",
        std::process::id()
    ));
    std::fs::write(&path, &task.text).unwrap();
    let episodes = episodes.to_string();
    let report = json(&pathint(&[
        "run",
        path.to_str().unwrap(),
        "--episodes",
        &episodes,
        "--sampler",
        sampler,
        "--quiet",
        "--json",
    ]));
    std::fs::remove_file(&path).unwrap();
    report["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| Outcome {
            error: e["object_error"].as_f64().unwrap_or(f64::INFINITY),
            settle: e["object_settle_time"].as_f64().unwrap_or(duration),
        })
        .collect()
}

/// `tasks` tasks drawn from `seed`, `episodes` episodes each of `duration` s: prints a line
/// per task and asserts that the default is not worse than `nominal` (see the module doc). A
/// final distance counts as at most 0.3 m in the paired difference: beyond that a push has
/// failed (the counts of placed objects compare those), and one runaway would otherwise
/// decide the mean.
fn study(seed: u64, tasks: usize, episodes: usize, duration: f64, free: bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut settle, mut error) = (Vec::new(), Vec::new());
    let (mut placed_default, mut placed_nominal) = (0, 0);
    for index in 0..tasks {
        let task = draw(&mut rng, duration, free);
        let ours = run(&task, (seed, index), "adaptive", episodes, duration);
        let nominal = run(&task, (seed, index), "nominal", episodes, duration);
        let placed = |o: &[Outcome]| o.iter().filter(|o| o.error <= 0.3).count();
        placed_default += placed(&ours);
        placed_nominal += placed(&nominal);
        for (a, b) in ours.iter().zip(&nominal) {
            settle.push(a.settle - b.settle);
            error.push(a.error.min(0.3) - b.error.min(0.3));
        }
        let med =
            |o: &[Outcome], f: fn(&Outcome) -> f64| median(&o.iter().map(f).collect::<Vec<_>>());
        println!(
            "task {index}: {} | default {}/{episodes} placed, {:.2} cm, {:.2} s | nominal {}/{episodes}, {:.2} cm, {:.2} s",
            task.summary,
            placed(&ours),
            100.0 * med(&ours, |o| o.error),
            med(&ours, |o| o.settle),
            placed(&nominal),
            100.0 * med(&nominal, |o| o.error),
            med(&nominal, |o| o.settle),
        );
    }
    let (ds, ses) = mean_and_std_error(&settle);
    let (de, see) = mean_and_std_error(&error);
    println!(
        "default - nominal over {} paired episodes: settle time {ds:.3} s (se {ses:.3}), \
         final distance {:.3} cm (se {:.3}); placed {placed_default} against {placed_nominal}",
        settle.len(),
        100.0 * de,
        100.0 * see
    );
    assert!(placed_default >= placed_nominal);
    assert!(ds <= 2.0 * ses, "settle time: {ds} (se {ses})");
    assert!(de <= 2.0 * see, "final distance: {de} (se {see})");
}

/// The CI variant: 4 drawn tasks, 3 episodes of 10 s each.
#[test]
fn on_drawn_pushing_tasks_the_default_is_not_worse_than_nominal() {
    study(2812, 4, 3, 10.0, false);
}

/// The same with the objects free on a floor (they can tip and roll): 2 drawn tasks, 2
/// episodes of 10 s each. Ignored: a free object's push is not reproducible run to run (four
/// runs of the same binary on an idle machine gave four different tables, the default placing
/// 0 to 2 of task 0's and 1 to 2 of task 1's episodes), so this gate decides nothing until
/// that is found and removed.
#[test]
#[ignore = "free-object pushes differ run to run: not a gate until they are reproducible"]
fn on_drawn_free_pushing_tasks_the_default_is_not_worse_than_nominal() {
    study(2814, 2, 2, 10.0, true);
}

/// The study with free objects: 10 drawn tasks, 5 episodes of 15 s each:
/// `cargo test --release --test push_study -- --ignored --nocapture`.
#[test]
#[ignore]
fn on_more_drawn_free_pushing_tasks_the_default_is_not_worse_than_nominal() {
    study(2815, 10, 5, 15.0, true);
}

/// The study: 10 drawn tasks, 5 episodes of 15 s each (about 10 minutes on 2 cores):
/// `cargo test --release --test push_study -- --ignored --nocapture`.
#[test]
#[ignore]
fn on_more_drawn_pushing_tasks_the_default_is_not_worse_than_nominal() {
    study(2813, 10, 5, 15.0, false);
}
