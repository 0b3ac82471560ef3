//! Swept killing: thin walls cannot be tunnelled through, box corners are exact.

mod common;
use common::*;
use parry3d::math::{Pose, Vector};
use parry3d::shape::SharedShape;
use pathint::cost::{Hazards, Region};

fn wall(center: [f32; 3], half: [f32; 3]) -> Region {
    Region::new(
        SharedShape::cuboid(half[0], half[1], half[2]),
        Pose::from_translation(Vector::new(center[0], center[1], center[2])),
    )
}

#[test]
fn thin_wall_kills_a_particle_that_crosses_it_in_one_step() {
    // A wall 1e-4 thick midway between two states 0.1 apart: neither end point is inside.
    let hazards = Hazards {
        killing: vec![wall([0.05, 0.0, 0.0], [0.5e-4, 10.0, 10.0])],
        potentials: vec![],
    };
    let ball = SharedShape::ball(1e-3);
    let from = Pose::from_translation(Vector::new(0.0, 0.0, 0.0));
    let to = Pose::from_translation(Vector::new(0.1, 0.0, 0.0));
    assert!(hazards.kills(&*ball, &from, &to));
    let short = Pose::from_translation(Vector::new(0.04, 0.0, 0.0));
    assert!(!hazards.kills(&*ball, &from, &short));
}

#[test]
fn passing_a_box_corner_is_not_a_kill() {
    // The segment passes the corner (1, 1) of a box at distance 0.03 > radius 0.02, although
    // the swept bounding boxes overlap.
    let hazards = Hazards {
        killing: vec![wall([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])],
        potentials: vec![],
    };
    let ball = SharedShape::ball(0.02);
    let d = 0.03 * std::f32::consts::SQRT_2;
    let from = Pose::from_translation(Vector::new(0.5, 1.5 + d, 0.0));
    let to = Pose::from_translation(Vector::new(1.5 + d, 0.5, 0.0));
    assert!(!hazards.kills(&*ball, &from, &to));
    let ball = SharedShape::ball(0.05);
    assert!(hazards.kills(&*ball, &from, &to));
    // The same with the exact f64 primitive the scenario loader builds.
    let exact = Hazards {
        killing: vec![Region::cuboid([0.0; 3], [1.0; 3])],
        potentials: vec![],
    };
    assert!(!exact.kills(&*SharedShape::ball(0.02), &from, &to));
    assert!(exact.kills(&*SharedShape::ball(0.05), &from, &to));
}

#[test]
fn rollouts_die_at_a_thin_wall_they_jump_over() {
    // dt = 0.02 at 1 m/s: each step travels 0.02, the wall is 1e-4 thick and lies between
    // grid points, and its only opening is far away.
    let scenario = slit_scenario(1.0, 1.0, 1.01, 2.0, &[(50.0, 60.0)], None, 1000);
    let e = controller(&scenario)
        .estimate(&state(&scenario, [0.0, 0.0, 0.0]), 0.0)
        .unwrap()
        .estimate;
    assert_eq!(e.alive_fraction, 0.0);
    assert_eq!(e.cost_to_go, f64::INFINITY);
    assert!(e.control.iter().all(|u| u.is_finite()));
}

/// An arm whose start puts a mesh link around an obstacle is refused (exit 2, the link named),
/// not run with every rollout dead at its first step: the start test of a probe at rest is an
/// overlap test (parry's linear cast reports no hit without motion). Here a 2 cm ball at
/// arm7's link4 origin, in the ready pose of arm_reach.toml.
#[test]
fn a_start_inside_an_obstacle_is_refused_for_a_mesh_link() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let inspect = json(&pathint(&[
        "inspect",
        "robots/arm7_description/urdf/arm7.urdf",
        "--link",
        "link4",
        "--q",
        "joint2=-0.785,joint4=-2.356,joint6=1.571,joint7=0.785",
        "--json",
    ]));
    let p: Vec<f64> = inspect["position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let text = std::fs::read_to_string(dir.join("arm_reach.toml")).unwrap()
        + &format!(
            "[[obstacle]]\nshape = \"ball\"\nradius = 0.02\ncenter = [{}, {}, {}]\n",
            p[0], p[1], p[2]
        );
    // Beside the bundled one, so that its relative paths hold.
    let path = dir.join("start_inside_link4.toml");
    std::fs::write(&path, text).unwrap();
    let out = pathint(&["estimate", path.to_str().unwrap(), "--samples", "10"]);
    std::fs::remove_file(&path).unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("the start is inside a killing set") && err.contains("link"),
        "{err}"
    );
}
