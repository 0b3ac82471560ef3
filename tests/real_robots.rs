//! Real robot files as users bring them: the Franka Panda and the UR5 of example-robot-data,
//! with their SRDFs. The files are fetched from PyPI by `robots/tools/fetch_example_robot_data.py`
//! (run here when they are missing; it needs pip and the package registry, as CI has).

mod common;
use common::{json, pathint};
use std::path::Path;
use std::process::Command;
use std::sync::Once;

const PANDA_SRDF: &str = "../robots/example-robot-data/robots/panda_description/srdf/panda.srdf";

fn fetch() {
    static FETCH: Once = Once::new();
    FETCH.call_once(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let out = Command::new("python3")
            .arg(root.join("robots/tools/fetch_example_robot_data.py"))
            .output()
            .expect("python3 runs");
        assert!(
            out.status.success(),
            "fetching example-robot-data failed: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    });
}

/// `run SCENARIO --episodes 10 --seed 1 --json`: every episode survives and ends within 2 cm.
fn reaches_in_ten_of_ten(scenario: &str) {
    fetch();
    let report = json(&pathint(&[
        "run",
        scenario,
        "--episodes",
        "10",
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
    assert!(
        errors.iter().all(|&e| e < 0.02),
        "{scenario}: reach errors {errors:?}"
    );
    let ess = report["summary"]["median_ess_fraction"].as_f64().unwrap();
    assert!(ess >= 0.1, "{scenario}: median ESS fraction {ess}");
}

#[test]
fn the_panda_reaches_within_2_cm_in_10_of_10() {
    reaches_in_ten_of_ten("scenarios/panda_reach.toml");
}

#[test]
fn the_ur5_reaches_within_2_cm_in_10_of_10() {
    reaches_in_ten_of_ten("scenarios/ur5_reach.toml");
}

/// The Panda's ready pose with its fingers closed and free to move (not locked): they touch.
/// Without the SRDF that is a start inside a killing set (exit 2, both fingers named); the
/// SRDF, whose `disable_collisions` include the finger pair, makes it valid.
#[test]
fn the_srdf_makes_the_pandas_closed_ready_pose_valid() {
    fetch();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let text = std::fs::read_to_string(dir.join("panda_reach.toml")).unwrap();
    assert!(text.contains(PANDA_SRDF), "the scenario names the SRDF");
    for (srdf, ok) in [("false", false), (&format!("\"{PANDA_SRDF}\"")[..], true)] {
        let variant = text
            .replace(&format!("\"{PANDA_SRDF}\""), srdf)
            .replace("locked = [\"panda_finger_joint1\"]", "")
            .replace("start = \"default\"", "start = { panda_joint2 = -0.785398, panda_joint4 = -2.35619, panda_joint6 = 1.5707, panda_joint7 = 0.785398 }");
        // Beside the bundled one, so that its relative paths hold.
        let path = dir.join(format!("panda_closed_{ok}.toml"));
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
