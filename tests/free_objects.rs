//! Free objects: bodies with all six degrees of freedom that fall under gravity onto the
//! scene's obstacles, tip and fall off edges. Scenes are drawn at random (solids, sizes,
//! masses, surfaces, heights; ranges and seeds below) and checked against statics (a body
//! dropped on a table comes to rest on its top), against the planar objects (what a free one
//! does that a planar one cannot), against themselves (a restore does not depend on the
//! world's past) and across thread counts.

mod common;
use common::{pushing_episodes, refuses_to_run, simulate, write_temp as write};
use pathint::plant::{Plant, PlantState, PointMass, RolloutBatch};
use pathint::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The table's top, m: a box of 1 x 1 m about the origin, 10 cm thick.
const TOP: f64 = 0.1;
const TABLE: &str = "[[obstacle]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.05]\n\
                     half_extents = [0.5, 0.5, 0.05]\n";

/// An OBJ file of a box of half extents `half` centred on its frame's origin, its six faces
/// as twelve triangles.
fn box_mesh(name: &str, half: [f64; 3]) -> String {
    let mut text = String::new();
    // Vertex i (1-based in OBJ: i + 1) has x from bit 0, y from bit 1, z from bit 2.
    for i in 0..8 {
        let sign = |bit: usize| if i & (1 << bit) != 0 { 1.0 } else { -1.0 };
        let [x, y, z] = [0, 1, 2].map(|a| sign(a) * half[a]);
        text += &format!("v {x} {y} {z}\n");
    }
    let faces = [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ];
    for [a, b, c, d] in faces {
        text += &format!("f {a} {b} {c}\nf {a} {c} {d}\n");
    }
    write(name, &text)
}

/// A random upright solid's TOML keys and the height of its centre above what it rests on: a
/// cylinder, a box, a ball, or a box's mesh (an OBJ file, scaled).
fn solid(rng: &mut ChaCha8Rng) -> (String, f64) {
    let r: f64 = rng.random_range(0.03..0.1);
    match rng.random_range(0..4) {
        0 => (
            format!(
                "shape = \"cylinder\"\nradius = {r}\nhalf_height = {}\n",
                0.7 * r
            ),
            0.7 * r,
        ),
        1 => (
            format!(
                "shape = \"box\"\nhalf_extents = [{r}, {}, {}]\n",
                0.8 * r,
                0.6 * r
            ),
            0.6 * r,
        ),
        2 => (format!("shape = \"ball\"\nradius = {r}\n"), r),
        _ => {
            let scale: f64 = rng.random_range(0.5..2.0);
            let half = [r, 0.8 * r, 0.6 * r].map(|h| h / scale);
            let file = box_mesh(&format!("box_{}.obj", rng.random::<u32>()), half);
            (
                format!(
                    "shape = \"mesh\"\nmesh = \"{file}\"\nscale = [{scale}, {scale}, {scale}]\n"
                ),
                0.6 * r,
            )
        }
    }
}

/// A pusher (an upright cylinder of radius 0.1 m) at `pusher` and one `motion` object of
/// `solid` whose centre starts at `height` over the table's point `at`.
fn scene(
    solid: &str,
    motion: &str,
    mass: f64,
    friction: f64,
    at: [f64; 2],
    height: f64,
) -> Scenario {
    let text = format!(
        "name = \"drop\"\n\
         [plant]\ntype = \"point_mass\"\nradius = 0.1\nhalf_height = 0.05\n\
         control = \"force\"\nactuated = [\"x\", \"y\"]\ndamping = 1.0\nstart = [2.0, 2.0, 0.15]\n\
         [[object]]\nname = \"o\"\n{solid}mass = {mass}\nfriction = {friction}\n\
         motion = \"{motion}\"\nheight = {height}\nstart = [{}, {}]\n\
         {TABLE}\
         [noise]\nnu = 1.0\nR = 0.1\n\
         [task]\nduration = 1.0\ndt = 0.02\n\
         running_cost = [{{ type = \"object\", object = \"o\", target = [0.0, 0.0] }}]\n",
        at[0], at[1]
    );
    Scenario::parse(&text, Path::new("drop.toml")).expect("generated scene is valid")
}

fn plant(s: &Scenario) -> PointMass {
    s.point_mass_problem().unwrap().plant
}

/// `steps` steps of slot 0 of `batch` from `start` without input, with the states.
fn coast<B: RolloutBatch>(batch: &mut B, start: &PlantState, steps: usize) -> Vec<PlantState> {
    simulate(batch, start, &[0.0, 0.0], steps)
}

/// The object's coordinates: x, y, z, rx, ry, rz after the pusher's x, y, z.
const Z: usize = 5;

/// Dropped from 2-30 cm above the table, a free body falls (by `g t^2 / 2` until it lands)
/// and comes to rest on the top: its centre at the top plus its half height within 3 mm
/// (Rapier lets contacts sink by up to a millimetre), level within 0.05 rad, its speed below
/// 1 cm/s after 3 s.
#[test]
fn a_free_body_dropped_on_a_table_comes_to_rest_on_its_top() {
    let mut rng = ChaCha8Rng::seed_from_u64(2812);
    let mut meshes = 0;
    for case in 0..16 {
        let (keys, half) = solid(&mut rng);
        meshes += keys.contains("mesh") as usize;
        let drop: f64 = rng.random_range(0.02..0.3);
        let at = [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)];
        let s = scene(
            &keys,
            "free",
            rng.random_range(0.05..2.0),
            rng.random_range(0.1..1.0),
            at,
            TOP + half + drop,
        );
        let p = plant(&s);
        let start = s.start_state(None);
        assert_eq!(start.q.len(), 9, "case {case}: 3 + 6 coordinates");
        assert!((start.q[Z] - (TOP + half + drop)).abs() < 1e-12);
        let path = coast(&mut p.batch(1, s.dt), &start, 150);
        // In free fall for the first 0.1 s (it falls at most 5 cm by then): g t^2 / 2.
        let fall_steps = 5;
        let fell = start.q[Z] - path[fall_steps].q[Z];
        let t = fall_steps as f64 * s.dt;
        if drop > 0.06 {
            assert!(
                (fell - 0.5 * 9.81 * t * t).abs() < 0.1 * 0.5 * 9.81 * t * t,
                "case {case}: fell {fell} m in {t} s"
            );
        }
        let end = path.last().unwrap();
        let z = end.q[Z];
        assert!(
            (z - (TOP + half)).abs() < 3e-3,
            "case {case}: at rest at {z}, the top plus its half height is {}",
            TOP + half
        );
        let tilt = end.q[Z + 1].hypot(end.q[Z + 2]);
        assert!(tilt < 0.05, "case {case}: tilted by {tilt} rad");
        let speed = end.v[3..6].iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(speed < 1e-2, "case {case}: still moving at {speed} m/s");
        for (a, b) in end.q[3..5].iter().zip(&at) {
            assert!(
                (a - b).abs() < 0.01,
                "case {case}: slid from {at:?} to {:?}",
                &end.q[3..5]
            );
        }
    }
    assert!(meshes > 0, "no mesh was drawn");
}

/// Slid off the table's edge at 1-2 m/s, a free body leaves the top and falls (its centre
/// below the top after a second); a planar one slides on in its plane at its height.
#[test]
fn a_free_body_slides_off_the_edge_and_falls_where_a_planar_one_cannot() {
    let mut rng = ChaCha8Rng::seed_from_u64(2813);
    for case in 0..6 {
        let (keys, half) = solid(&mut rng);
        let speed: f64 = rng.random_range(1.0..2.0);
        let mass = rng.random_range(0.1..1.0);
        let free = scene(&keys, "free", mass, 0.1, [0.35, 0.0], TOP + half);
        let p = plant(&free);
        let mut start = free.start_state(None);
        start.v[3] = speed;
        let path = coast(&mut p.batch(1, free.dt), &start, 50);
        let end = path.last().unwrap();
        assert!(
            end.q[3] > 0.5,
            "case {case}: still on the table at x = {}",
            end.q[3]
        );
        assert!(
            end.q[Z] < TOP,
            "case {case}: did not fall: z = {}",
            end.q[Z]
        );

        let planar = scene(&keys, "planar", mass, 0.1, [0.35, 0.0], TOP + half);
        let p = plant(&planar);
        let mut start = planar.start_state(None);
        assert_eq!(start.q.len(), 6, "case {case}: 3 + 3 coordinates");
        start.v[3] = speed;
        let path = coast(&mut p.batch(1, planar.dt), &start, 50);
        assert!(
            path.last().unwrap().q[3] > 0.5,
            "case {case}: the planar one stopped"
        );
    }
}

/// A free body restored in a world that just simulated another drop follows the same path,
/// bit for bit, as in a fresh world (through its landing, where the contacts begin).
#[test]
fn a_free_restore_does_not_depend_on_the_world_s_past() {
    let mut rng = ChaCha8Rng::seed_from_u64(2814);
    for case in 0..8 {
        let (keys, half) = solid(&mut rng);
        let s = scene(
            &keys,
            "free",
            rng.random_range(0.1..2.0),
            0.5,
            [0.0, 0.0],
            TOP + half + 0.1,
        );
        let p = plant(&s);
        let start = s.start_state(None);
        let mut tipped = start.clone();
        tipped.q[Z + 1] = rng.random_range(-1.0..1.0);
        tipped.v[3] = rng.random_range(-1.0..1.0);
        let fresh = coast(&mut p.batch(1, s.dt), &tipped, 40);
        let mut used = p.batch(1, s.dt);
        coast(&mut used, &start, 60);
        let again = coast(&mut used, &tipped, 40);
        assert_eq!(fresh, again, "case {case}: the restore depends on the past");
    }
}

/// cylinder_push with its cart free on a floor: episodes are the same at 1 and 2 threads.
#[test]
fn free_pushing_episodes_are_the_same_at_one_and_two_threads() {
    let text = free_cylinder_push().replace("duration = 15.0", "duration = 0.6");
    let path = write("free_cylinder_push_short.toml", &text);
    for sampler in ["adaptive", "nominal"] {
        let run = |threads: &str| pushing_episodes(&path, 2, sampler, threads);
        assert_eq!(run("1"), run("2"), "{sampler}");
    }
}

/// cylinder_push with the cart free, standing on a floor a millimetre below the pusher's base
/// (which the floor would kill), where the planar cart's base is.
fn free_cylinder_push() -> String {
    let base = std::fs::read_to_string("scenarios/cylinder_push.toml").unwrap();
    let text = base.replace(
        "damping = 4.0\nstart = { ring = 2.0 }",
        "damping = 4.0\nmotion = \"free\"\nheight = -0.001\nstart = { ring = 2.0 }",
    ) + "\n[[obstacle]]\nshape = \"box\"\ncenter = [0.0, 0.0, -0.601]\nhalf_extents = [10.0, 10.0, 0.5]\n";
    assert_ne!(text, base);
    text
}

#[test]
fn free_objects_refuse_what_they_cannot_do() {
    let base = std::fs::read_to_string("scenarios/cylinder_push.toml").unwrap();
    // The cart's solid (the pusher's keys differ) and the text of a flat mesh.
    const CART_SOLID: &str = "shape = \"cylinder\"\nradius = 0.25\nhalf_height = 0.1\n";
    const CART: &str = "shape = \"cylinder\"\nradius = 0.25\nhalf_height = 0.1\nmass";
    let flat = write(
        "flat.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n",
    );
    let cases = [
        (
            base.replace(
                "damping = 4.0\nstart = { ring = 2.0 }",
                "damping = 4.0\nmotion = \"free\"\nstart = { ring = 2.0 }",
            ),
            "a free object falls under gravity onto the [[obstacle]]s",
        ),
        (
            base.replace(
                "damping = 4.0\nstart = { ring = 2.0 }",
                "damping = 4.0\nmotion = \"flying\"\nstart = { ring = 2.0 }",
            ),
            "unknown motion \"flying\"",
        ),
        (
            base.replace(CART, "shape = \"mesh\"\nmass"),
            "`object.mesh`: is required for a mesh",
        ),
        (
            base.replace(CART, "shape = \"mesh\"\nmesh = \"nowhere.stl\"\nmass"),
            "nowhere.stl is not a readable mesh: no such file",
        ),
        (
            base.replace(CART, &format!("shape = \"mesh\"\nmesh = \"{flat}\"\nmass")),
            "convex hull has no volume",
        ),
        (
            base.replace(CART, &format!("{CART_SOLID}scale = [2.0, 2.0, 2.0]\nmass")),
            "`object.scale`: belongs to a shape = \"mesh\" object",
        ),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        assert_ne!(text, &base, "case {i} changed nothing");
        let path = write(&format!("bad_free_{i}.toml"), text);
        refuses_to_run(&path, &format!("case {i}"), needle);
    }
}
