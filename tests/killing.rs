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
        contact: None,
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
        contact: None,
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
        contact: None,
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

/// A clearance grows an obstacle for the rollouts by exactly that distance, corners rounded:
/// a box probe 7 cm from a box's corner (diagonally) is within a 10 cm clearance, one 11.3 cm
/// away is not, though a box grown by 10 cm on every side would contain it; a ball probe
/// (the exact f64 primitive) is within it at 9.9 cm from a face and not at 10.1.
#[test]
fn a_clearance_grows_an_obstacle_by_its_distance_with_rounded_corners() {
    let grown = Region::cuboid([0.0; 3], [1.0, 1.0, 1.0])
        .grown(0.1)
        .expect("a box grows");
    let hazards = Hazards {
        killing: vec![grown],
        potentials: vec![],
        contact: None,
    };
    let probe = SharedShape::cuboid(0.01, 0.01, 0.01);
    let at = |x: f32, y: f32| Pose::from_translation(Vector::new(x, y, 0.0));
    // The probe's nearest corner at (1.05, 1.05): 0.0707 from the box's edge.
    assert!(hazards.kills(&*probe, &at(1.06, 1.06), &at(1.06, 1.06)));
    // At (1.08, 1.08): 0.113 from the edge, inside the unrounded grown box.
    assert!(!hazards.kills(&*probe, &at(1.09, 1.09), &at(1.09, 1.09)));
    let ball = SharedShape::ball(0.01);
    assert!(hazards.kills(&*ball, &at(1.109, 0.0), &at(1.109, 0.0)));
    assert!(!hazards.kills(&*ball, &at(1.111, 0.0), &at(1.111, 0.0)));
    assert!(
        Region::new(SharedShape::ball(1.0), Pose::IDENTITY)
            .grown(0.1)
            .is_none()
    );
    assert!(Region::ball([0.0; 3], 1.0).grown(-0.1).is_none());
}

/// A slab infinite in z beside the straight path of a point mass that drifts along x and
/// can only move in z (its noise and control change nothing about the distance): the path
/// passes 5 cm from the slab's face.
fn slab_scenario(clearance: Option<f64>) -> String {
    let clearance = clearance.map_or(String::new(), |c| format!("clearance = {c}\n"));
    let text = format!(
        "name = \"slab\"\n[plant]\ntype = \"point_mass\"\nradius = 0.01\nactuated = [\"z\"]\n\
         drift = [1.0, 0.0, 0.0]\n[noise]\nnu = 0.01\nlambda = 0.01\n[task]\nduration = 1.0\n\
         dt = 0.02\n[[obstacle]]\nshape = \"box\"\ncenter = [0.5, 0.0, 0.0]\n\
         half_extents = [0.05, 0.04, 1000.0]\n{clearance}[controller]\nsamples = 20\n"
    );
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slab_{}.toml", clearance.len()));
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

/// Rollouts die entering an obstacle's clearance; the plant only on contact: with a 10 cm
/// clearance every rollout of the steps that enter it beside the slab dies (the steps are
/// counted) and the plant, 5 cm from it, survives; without one nothing dies. A start within
/// the clearance is no death (a rollout within it dies only by coming nearer): the episode
/// runs and the plant, whose noise cannot move it nearer, survives with no step all dead. A
/// negative clearance, or one on a potential, is refused.
#[test]
fn rollouts_keep_the_clearance_and_the_plant_dies_on_contact() {
    let run = |path: &str, start: &str| {
        pathint(&["run", path, "--start", start, "--seed", "3", "--json"])
    };
    let cleared = json(&run(&slab_scenario(Some(0.1)), "0,0.1,0"));
    let e = &cleared["episodes"][0];
    assert_eq!(e["survived"], true, "{e}");
    assert!(e["dead_steps"].as_u64().unwrap() > 0, "{e}");
    let plain = json(&run(&slab_scenario(None), "0,0.1,0"));
    let e = &plain["episodes"][0];
    assert_eq!(e["survived"], true, "{e}");
    assert_eq!(e["dead_steps"].as_u64(), Some(0), "{e}");

    let inside = json(&run(&slab_scenario(Some(0.1)), "0.5,0.1,0"));
    let e = &inside["episodes"][0];
    assert_eq!(e["survived"], true, "{e}");
    assert_eq!(e["dead_steps"].as_u64(), Some(0), "{e}");

    for (bad, needle) in [
        ("clearance = -0.1", "obstacle.clearance"),
        ("clearance = nan", "obstacle.clearance"),
    ] {
        let text = std::fs::read_to_string(slab_scenario(None))
            .unwrap()
            .replace("[controller]", &format!("{bad}\n[controller]"));
        let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("slab_bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = pathint(&["estimate", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains(needle), "{bad}: {err}");
    }
    let text = std::fs::read_to_string(slab_scenario(None))
        .unwrap()
        .replace(
            "[controller]",
            "[[potential]]\nshape = \"ball\"\ncenter = [2.0, 0.0, 0.0]\nradius = 0.1\nrate = 1.0\n\
         clearance = 0.1\n[controller]",
        );
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("slab_potential.toml");
    std::fs::write(&path, text).unwrap();
    let out = pathint(&["estimate", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("potential.clearance"), "{err}");
}
