//! Real robot files as users bring them: the Franka Panda and the UR5 of example-robot-data,
//! with their SRDFs. The files are fetched from PyPI by `robots/tools/fetch_example_robot_data.py`
//! (run here when they are missing; it needs pip and the package registry, as CI has).

mod common;
use common::{fetch_example_robot_data as fetch, json, pathint};
use std::path::Path;

const PANDA_SRDF: &str = "../robots/example-robot-data/robots/panda_description/srdf/panda.srdf";

/// `run SCENARIO --episodes E --seed 1 --json`: every episode survives and ends within 2 cm.
fn reaches_in_every_episode(scenario: &str, episodes: usize) {
    fetch();
    let report = json(&pathint(&[
        "run",
        scenario,
        "--episodes",
        &episodes.to_string(),
        "--seed",
        "1",
        "--json",
    ]));
    let errors: Vec<f64> = report["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            assert_eq!(e["survived"], true, "{scenario}: {e}");
            e["reach_error"].as_f64().unwrap()
        })
        .collect();
    assert_eq!(errors.len(), episodes);
    assert!(
        errors.iter().all(|&e| e < 0.02),
        "{scenario}: reach errors {errors:?}"
    );
    let ess = report["summary"]["median_ess_fraction"].as_f64().unwrap();
    assert!(ess >= 0.1, "{scenario}: median ESS fraction {ess}");
}

/// The real robots' reaches: the free ones (the Panda, velocity- and torque-driven, its true
/// plant Rapier's multibody pipeline and its rollouts the joint-space model; the UR5) and
/// the bundled obstacle reaches, every controller setting at its default (other seeds and
/// the sampler compared with `nominal`: docs/theory.md, Clearance, and tests/random_reach.rs).
const REAL_REACHES: [&str; 6] = [
    "scenarios/panda_reach.toml",
    "scenarios/panda_reach_torque.toml",
    "scenarios/ur5_reach.toml",
    "scenarios/arm_reach_around_obstacle.toml",
    "scenarios/panda_around_box.toml",
    "scenarios/ur5_past_ball.toml",
];

/// CI's share of the claim below: episodes 0-4 of each (seed 1), all within 2 cm.
#[test]
fn the_real_reaches_end_within_2_cm_in_5_of_5() {
    for scenario in REAL_REACHES {
        reaches_in_every_episode(scenario, 5);
    }
}

/// The claim docs/urdf_arms.md quotes: 10 of 10 within 2 cm at seed 1, for each (about 3
/// minutes).
#[test]
#[ignore = "three minutes; CI runs the first 5 episodes of each"]
fn the_real_reaches_end_within_2_cm_in_10_of_10() {
    for scenario in REAL_REACHES {
        reaches_in_every_episode(scenario, 10);
    }
}

/// The Panda's ready pose with its fingers free to move (not locked), squeezed 2 mm past
/// closed (limits ignored): they overlap by about 4 mm. Without the SRDF that is a start
/// inside a killing set (exit 2, both fingers named); the SRDF, whose `disable_collisions`
/// include the finger pair, makes it valid. Closed (`q = 0`) they overlap by 0.04 mm, which
/// the self-collision test takes for touching (see docs/urdf_arms.md): valid either way.
#[test]
fn the_srdf_makes_the_pandas_closed_ready_pose_valid() {
    fetch();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let text = std::fs::read_to_string(dir.join("panda_reach.toml")).unwrap();
    assert!(text.contains(PANDA_SRDF), "the scenario names the SRDF");
    let cases = [
        ("false", -0.002, false),
        (&format!("\"{PANDA_SRDF}\"")[..], -0.002, true),
        ("false", 0.0, true),
    ];
    for (i, (srdf, fingers, ok)) in cases.into_iter().enumerate() {
        let variant = text
            .replace(&format!("\"{PANDA_SRDF}\""), srdf)
            .replace("locked = [\"panda_finger_joint1\"]", "")
            .replace("joint_limits = \"kill\"", "joint_limits = \"ignore\"")
            .replace("start = \"default\"", &format!("start = {{ panda_joint2 = -0.785398, panda_joint4 = -2.35619, panda_joint6 = 1.5707, panda_joint7 = 0.785398, panda_finger_joint1 = {fingers} }}"));
        // Beside the bundled one, so that its relative paths hold.
        let path = dir.join(format!("panda_closed_{i}.toml"));
        std::fs::write(&path, variant).unwrap();
        let out = pathint(&[
            "estimate",
            path.to_str().unwrap(),
            "--samples",
            "20",
            "--sampler",
            "naive",
        ]);
        std::fs::remove_file(&path).unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        if ok {
            assert_eq!(out.status.code(), Some(0), "{err}");
        } else {
            assert_eq!(out.status.code(), Some(2), "{err}");
            assert!(
                err.contains("`panda_leftfinger`") && err.contains("`panda_rightfinger`"),
                "{err}"
            );
        }
    }
}

/// The Panda's and the UR5's mesh hulls (72 to 220 vertices) cut down to the default budget:
/// each collision shape contains its mesh's hull and reaches at most its stated error beyond
/// it. Checked on support functions (`max over the shape of d.p`) in 20 000 random directions:
/// one convex set contains another where its support function is at least the other's in every
/// direction, and their Hausdorff distance is the largest difference.
#[test]
fn mesh_hulls_cut_to_the_budget_contain_the_meshes_hulls() {
    use parry3d::math::Vector;
    use parry3d::shape::SupportMap;
    use pathint::plant::{ArmOptions, DEFAULT_HULL_VERTICES, Plant, UrdfArm};
    use pathint::urdf::{PackagePaths, RobotModel};
    use rand::{Rng, SeedableRng};
    fetch();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/example-robot-data/robots");
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for urdf in [
        "panda_description/urdf/panda.urdf",
        "ur_description/urdf/ur5_robot.urdf",
    ] {
        let arm = |hull_vertices| {
            let model = RobotModel::load(&root.join(urdf), &PackagePaths::default()).unwrap();
            let options = ArmOptions {
                hull_vertices,
                ..ArmOptions::default()
            };
            UrdfArm::new(model, options).unwrap()
        };
        let (whole, cut) = (arm(None), arm(Some(DEFAULT_HULL_VERTICES)));
        assert!(whole.simplified_hulls().is_empty());
        let costs = cut.simplified_hulls();
        let meshes = whole
            .probes()
            .iter()
            .filter(|p| p.as_convex_polyhedron().is_some())
            .count();
        assert_eq!(
            costs.len(),
            meshes,
            "{urdf}: every mesh hull is over budget"
        );
        let mut cut_hulls = 0;
        for (original, shape) in whole.probes().iter().zip(cut.probes()) {
            let Some(original) = original.as_convex_polyhedron() else {
                continue;
            };
            let (link, cost) = &costs[cut_hulls];
            cut_hulls += 1;
            let round = shape.as_round_convex_polyhedron().expect("a grown hull");
            assert!(round.inner_shape.points().len() <= DEFAULT_HULL_VERTICES);
            assert_eq!(cost.original_vertices, original.points().len());
            let mut reach: f32 = 0.0;
            for _ in 0..20_000 {
                let d = Vector::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .normalize();
                let outer = round.local_support_point(d).dot(d);
                let inner = original.local_support_point(d).dot(d);
                assert!(
                    outer >= inner,
                    "{urdf} {link}: the mesh's hull sticks out along {d}"
                );
                reach = reach.max(outer - inner);
            }
            assert!(
                (reach as f64) <= cost.error * (1.0 + 1e-4),
                "{urdf} {link}: {reach} m beyond the mesh's hull, error {}",
                cost.error
            );
        }
    }
}

/// `inspect` of the Panda without `--link`: its tool frame `panda_hand_tcp` (past the hand,
/// on fixed joints), not the file's last link (a finger on a slider).
#[test]
fn inspect_of_the_panda_reports_its_tool_frame() {
    fetch();
    let urdf = "robots/example-robot-data/robots/panda_description/urdf/panda.urdf";
    let out = pathint(&["inspect", urdf, "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("warning: joint"), "{err}");
    let v = json(&out);
    assert_eq!(v["link"], "panda_hand_tcp");
    assert_ne!(
        v["links"].as_array().unwrap().last().unwrap(),
        "panda_hand_tcp"
    );
}

/// `inspect --q default` takes the Panda's SRDF group state `default` (found in its package's
/// `srdf/`), as a scenario's `plant.start = "default"` does; an unknown name lists those there
/// are.
#[test]
fn inspect_takes_a_group_state_by_name() {
    fetch();
    let urdf = "robots/example-robot-data/robots/panda_description/urdf/panda.urdf";
    let out = pathint(&["inspect", urdf, "--q", "default", "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let v = json(&out);
    let q: Vec<(String, f64)> = v["q"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_str().unwrap().to_string(), p[1].as_f64().unwrap()))
        .collect();
    let value = |name: &str| q.iter().find(|(n, _)| n == name).map(|(_, v)| *v);
    // The SRDF's own digits (not pi/4).
    let srdf_joint2: f64 = "-0.785398".parse().unwrap();
    assert_eq!(value("panda_joint2"), Some(srdf_joint2), "{q:?}");
    assert_eq!(value("panda_joint4"), Some(-2.35619), "{q:?}");

    let out = pathint(&["inspect", urdf, "--q", "ready"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no group state `ready`") && err.contains("default"),
        "{err}"
    );
}
