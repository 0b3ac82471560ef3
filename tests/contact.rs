//! Contact: a point mass pushing free bodies in Rapier. Scenes are drawn at random (shapes,
//! sizes, masses, surfaces, speeds; ranges and seeds below), and checked against mechanics
//! (momentum), against themselves (a restore does not depend on what the world did before;
//! replicas sharing a world never touch) and across thread counts.

mod common;
use common::{pushing_episodes, refuses_to_run, simulate, write_temp as write};
use pathint::plant::{Plant, PlantState, PointMass, RolloutBatch};
use pathint::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// A random solid's TOML keys (a cylinder, box or ball of 0.1-0.3 m).
fn solid(rng: &mut ChaCha8Rng) -> String {
    let r: f64 = rng.random_range(0.1..0.3);
    match rng.random_range(0..3) {
        0 => format!(
            "shape = \"cylinder\"\nradius = {r}\nhalf_height = {}\n",
            0.5 * r
        ),
        1 => format!("shape = \"box\"\nhalf_extents = [{r}, {}, 0.1]\n", 0.8 * r),
        _ => format!("shape = \"ball\"\nradius = {r}\n"),
    }
}

/// A scene of one pusher (an upright cylinder of radius 0.2 m) and one object at the origin,
/// the pusher 0.6 m to its left, with the given masses, surfaces and damping.
fn scene(object_solid: &str, masses: [f64; 2], surface: [f64; 2], damping: f64) -> Scenario {
    let [friction, restitution] = surface;
    let text = format!(
        "name = \"push\"\n\
         [plant]\ntype = \"point_mass\"\nradius = 0.2\nhalf_height = 0.1\nmass = {}\n\
         control = \"force\"\nactuated = [\"x\", \"y\"]\nfriction = {friction}\n\
         restitution = {restitution}\ndamping = {damping}\nstart = [-0.6, 0.0, 0.0]\n\
         [[object]]\nname = \"box\"\n{object_solid}mass = {}\nfriction = {friction}\n\
         restitution = {restitution}\ndamping = {damping}\nstart = [0.0, 0.0]\n\
         [noise]\nnu = 1.0\nR = 0.1\n\
         [task]\nduration = 1.0\ndt = 0.02\n\
         running_cost = [{{ type = \"object\", object = \"box\", target = [1.0, 0.0] }}]\n",
        masses[0], masses[1]
    );
    Scenario::parse(&text, Path::new("push.toml")).expect("generated scene is valid")
}

fn plant(s: &Scenario) -> PointMass {
    s.point_mass_problem().unwrap().plant
}

/// A pusher launched at the object at `speed` (m/s), free of input after.
fn launched(p: &PointMass, speed: f64) -> PlantState {
    let mut s = p.state_with([-0.6, 0.0, 0.0], &[[0.0; 3]]);
    s.v[0] = speed;
    s
}

#[test]
fn a_restore_through_contact_does_not_depend_on_the_world_s_past() {
    let mut rng = ChaCha8Rng::seed_from_u64(28);
    for case in 0..12 {
        let masses = [rng.random_range(0.5..3.0), rng.random_range(0.5..3.0)];
        let surface = [rng.random_range(0.0..1.0), rng.random_range(0.0..0.5)];
        let s = scene(
            &solid(&mut rng),
            masses,
            surface,
            rng.random_range(0.0..2.0),
        );
        let p = plant(&s);
        let speed = rng.random_range(1.0..3.0);
        let push = [rng.random_range(0.0..5.0), rng.random_range(-2.0..2.0)];
        let dt = s.dt;
        // The state in the middle of the contact, from a run of its own.
        let through = simulate(&mut p.batch(1, dt), &launched(&p, speed), &push, 40);
        let touching = through
            .iter()
            .position(|x| x.v[3].abs() > 1e-3)
            .unwrap_or_else(|| panic!("case {case}: the object never moved"));
        let mid = &through[(touching + 2).min(40)];
        // A fresh world, and one that simulated another contact just before.
        let fresh = simulate(&mut p.batch(1, dt), mid, &push, 20);
        let mut used = p.batch(1, dt);
        simulate(&mut used, &launched(&p, 0.5 * speed), &[-push[0], 1.0], 30);
        let again = simulate(&mut used, mid, &push, 20);
        assert_eq!(fresh, again, "case {case}: the restore depends on the past");
        // And the run that reached `mid` continues as the restored one does, but for the f32
        // rounding of the object's yaw in the state.
        for (a, b) in through[(touching + 2).min(40)..].iter().zip(&fresh) {
            for (x, y) in a.q.iter().zip(&b.q) {
                assert!((x - y).abs() < 1e-4, "case {case}: {x} vs {y}");
            }
        }
    }
}

#[test]
fn replicas_sharing_a_world_never_touch() {
    let mut rng = ChaCha8Rng::seed_from_u64(2028);
    for case in 0..8 {
        let masses = [rng.random_range(0.5..3.0), rng.random_range(0.5..3.0)];
        let s = scene(&solid(&mut rng), masses, [0.5, 0.0], 1.0);
        let p = plant(&s);
        let capacity = rng.random_range(2..40);
        let mut world = p.batch(capacity, s.dt);
        // Every replica starts in the same place; only slot 0's pusher moves.
        let pushed = launched(&p, 2.0);
        let resting = p.state_with([-0.6, 0.0, 0.0], &[[0.0; 3]]);
        world.restore(0, &pushed);
        for slot in 1..capacity {
            world.restore(slot, &resting);
        }
        let mut s0 = pushed.clone();
        for _ in 0..40 {
            for slot in 0..capacity {
                world.apply(slot, &[0.0, 0.0]);
            }
            world.step();
        }
        world.read(0, &mut s0);
        assert!(s0.q[3] > 0.05, "case {case}: slot 0 pushed nothing");
        for slot in 1..capacity {
            let mut other = resting.clone();
            world.read(slot, &mut other);
            assert_eq!(
                other.q[3..6],
                resting.q[3..6],
                "case {case}: slot {slot} was hit"
            );
        }
    }
}

#[test]
fn a_head_on_push_keeps_the_momentum_it_had() {
    // Without damping or friction, with restitution 0, a pusher launched at a resting object
    // along their centres' line keeps the pair's momentum m1 v0; the contact ends with both
    // at the common speed m1 v0 / (m1 + m2), the pusher behind the object.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for case in 0..10 {
        let masses = [rng.random_range(0.5..3.0), rng.random_range(0.5..3.0)];
        let r: f64 = rng.random_range(0.1..0.3);
        let object = format!("shape = \"cylinder\"\nradius = {r}\nhalf_height = 0.1\n");
        let s = scene(&object, masses, [0.0, 0.0], 0.0);
        let p = plant(&s);
        let v0 = rng.random_range(1.0..3.0);
        let states = simulate(&mut p.batch(1, s.dt), &launched(&p, v0), &[0.0, 0.0], 100);
        let end = states.last().unwrap();
        let momentum = masses[0] * end.v[0] + masses[1] * end.v[3];
        let before = masses[0] * v0;
        // Rapier's contacts are soft (a spring-damper at its contact frequency): the pair's
        // momentum is exchanged exactly (equal and opposite impulses), up to f32 rounding.
        assert!(
            (momentum - before).abs() < 1e-4 * before,
            "case {case}: momentum {momentum} vs {before}"
        );
        let common = before / (masses[0] + masses[1]);
        assert!(
            end.v[3] >= common * 0.98 && end.v[0] <= common * 1.02,
            "case {case}: object {} pusher {} common {common}",
            end.v[3],
            end.v[0]
        );
        // Sideways nothing moves: upright cylinders touch along the line of their centres.
        let sideways = masses[0] * end.v[1] + masses[1] * end.v[4];
        assert!(sideways.abs() < 1e-4 * before, "case {case}: {sideways}");
        let lateral = end.v[1].abs().max(end.v[4].abs()) / common;
        assert!(
            lateral < 0.05,
            "case {case}: sideways {lateral} of the speed"
        );
    }
}

#[test]
fn episode_starts_are_drawn_on_their_rings_per_episode() {
    let s = common::bundled("cylinder_push.toml");
    let base = s.start_state(None);
    let mut angles = Vec::new();
    for e in 0..20 {
        let a = s.episode_start(&base, 1, e).unwrap();
        let b = s.episode_start(&base, 1, e).unwrap();
        assert_eq!(a, b, "a start is its episode's");
        let pusher = a.q[0].hypot(a.q[1]);
        let cart = a.q[3].hypot(a.q[4]);
        assert!((pusher - 1.0).abs() < 1e-12 && (cart - 2.0).abs() < 1e-12);
        // Apart: footprints of radius 0.25 each.
        assert!((a.q[0] - a.q[3]).hypot(a.q[1] - a.q[4]) > 0.5);
        angles.push(a.q[4].atan2(a.q[3]));
    }
    // Twenty uniform angles: their circular mean resultant is small (its expectation is
    // 1/sqrt(20) = 0.22; above 0.6 has probability exp(-20 0.36) < 1e-3).
    let (c, s2): (f64, f64) = angles
        .iter()
        .fold((0.0, 0.0), |(c, s), a| (c + a.cos(), s + a.sin()));
    let resultant = c.hypot(s2) / angles.len() as f64;
    assert!(resultant < 0.6, "angles cluster: {angles:?}");
}

#[test]
fn contact_episodes_are_the_same_at_one_and_two_threads() {
    let text = std::fs::read_to_string("scenarios/cylinder_push.toml")
        .unwrap()
        .replace("duration = 15.0", "duration = 0.6");
    let path = write("cylinder_push_short.toml", &text);
    for sampler in ["adaptive", "nominal"] {
        let run = |threads: &str| pushing_episodes(&path, 2, sampler, threads);
        assert_eq!(run("1"), run("2"), "{sampler}");
    }
}

#[test]
fn contact_scenarios_refuse_what_they_cannot_do() {
    let base = std::fs::read_to_string("scenarios/cylinder_push.toml").unwrap();
    let cases = [
        (
            base.replace(
                "object = \"cart\", target = [0.0, 0.0], weight = 5.0",
                "object = \"cat\", target = [0.0, 0.0], weight = 5.0",
            ),
            "no [[object]] is named \"cat\"",
        ),
        (
            base.replace("start = { ring = 2.0 }", "start = { ring = 0.0 }")
                .replace("start = { ring = 1.0 }", "start = { ring = 0.0 }"),
            "overlap in each of",
        ),
        (
            base.replace("start = { ring = 2.0 }", "start = { radius = 2.0 }"),
            "unknown key `radius`",
        ),
        (
            base.replace("mass = 1.0\nfriction", "mass = -1.0\nfriction"),
            "object.mass",
        ),
        (
            base.replace(
                "shape = \"cylinder\"\nradius = 0.25\nhalf_height = 0.1\nmass",
                "shape = \"cone\"\nmass",
            ),
            "unknown shape \"cone\"",
        ),
        (
            base.replace(
                "running_cost = [",
                "terminal_cost = { type = \"behind\", object = \"cart\", offset = 0.25 }\nrunning_cost = [",
            ),
            "`behind` is a running cost only",
        ),
        (
            base.replace(
                "running_cost = [",
                "terminal_cost = { type = \"quadratic\", axes = [\"cart.x\"], object = \"cart\" }\nrunning_cost = [",
            ),
            "`object` does not belong to a `quadratic` cost",
        ),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        assert_ne!(text, &base, "case {i} changed nothing");
        let path = write(&format!("bad_contact_{i}.toml"), text);
        refuses_to_run(&path, &format!("case {i}"), needle);
    }
}

/// A push whose `behind` cost aims elsewhere than its `object` cost is loaded with a warning
/// that names both targets; the bundled scenario, whose two agree, has none.
#[test]
fn a_push_whose_two_goals_disagree_is_warned_of() {
    let base = std::fs::read_to_string("scenarios/cylinder_push.toml").unwrap();
    let bundled = common::bundled("cylinder_push.toml");
    assert!(bundled.warnings.is_empty(), "{:?}", bundled.warnings);
    let text = base.replace(
        "target = [0.0, 0.0], offset = 0.25",
        "target = [0.5, 0.0], offset = 0.25",
    );
    assert_ne!(text, base);
    let path = write("cylinder_push_two_goals.toml", &text);
    let scenario = Scenario::load(Path::new(&path)).unwrap();
    assert!(
        scenario
            .warnings
            .iter()
            .any(|w| w.contains("[0.5, 0]") && w.contains("[0, 0]") && w.contains("same target")),
        "{:?}",
        scenario.warnings
    );
}
