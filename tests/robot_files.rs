//! Robot files as they come: every URDF of example-robot-data 6.0.0 (69 files in 39 robot
//! folders, fetched whole by `robots/tools/fetch_example_robot_data.py --all`) loads as a
//! model, with the SRDF its package ships, and builds as an arm, or is refused for a reason
//! that urdfdom, the ROS parser, refuses it for too.

mod common;
use common::{json, pathint, write_temp};
use pathint::plant::{ArmOptions, UrdfArm};
use pathint::urdf::srdf::Srdf;
use pathint::urdf::{PackagePaths, RobotModel};
use std::path::{Path, PathBuf};

const ROBOTS: &str = "robots/example-robot-data/robots";

/// The files refused, each with what the refusal must say and why urdfdom refuses it too.
const REFUSED: [(&str, &str, &str); 3] = [
    (
        "ur_description/urdf/ur3.urdf",
        "no links",
        "an empty <robot>: urdfdom's parseURDF fails with \"No link elements found\"",
    ),
    (
        "talos_data/robots/talos_full_v2.urdf",
        "not found",
        "meshes named package:///talos_data/...: an empty package name, which no package \
         lookup (ROS's resource retriever included) resolves",
    ),
    (
        "talos_data/robots/talos_full_v2_box.urdf",
        "not found",
        "the same package:/// mesh names as talos_full_v2",
    ),
];

/// The folder of every example-robot-data robot, fetched.
fn fetch_all() -> PathBuf {
    common::fetch_all_example_robot_data();
    Path::new(env!("CARGO_MANIFEST_DIR")).join(ROBOTS)
}

/// Every `.urdf` under `dir`, sorted.
fn urdfs(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else if p.extension().is_some_and(|x| x == "urdf") {
                found.push(p);
            }
        }
    }
    found.sort();
    found
}

/// Loads the model, its package's SRDF (when it has one) and builds the arm, as `run` does.
fn load(urdf: &Path) -> pathint::error::Result<(UrdfArm, Vec<String>)> {
    let model = RobotModel::load(urdf, &PackagePaths::default())?;
    let mut warnings = model.warnings.clone();
    let mut options = ArmOptions::default();
    if let Some(path) = Srdf::beside(urdf) {
        let srdf = Srdf::load(&path)?;
        let (pairs, skipped) = srdf.pairs_for(&model);
        warnings.extend(srdf.warnings);
        warnings.extend(skipped);
        options.self_collision_ignore = pairs;
    }
    Ok((UrdfArm::new(model, options)?, warnings))
}

#[test]
fn every_example_robot_data_file_loads_or_is_refused_as_urdfdom_refuses_it() {
    let dir = fetch_all();
    let files = urdfs(&dir);
    assert_eq!(files.len(), 69, "example-robot-data 6.0.0 has 69 URDFs");
    let mut wrong = Vec::new();
    let mut loaded = 0;
    for file in &files {
        let name = file
            .strip_prefix(&dir)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let expected = REFUSED.iter().find(|(f, ..)| *f == name);
        match (load(file), expected) {
            // A robot without moving joints (a quadrotor's base) loads too; `run` then says
            // that it has nothing to control.
            (Ok(_), None) => loaded += 1,
            (Err(e), Some((_, says, _))) if e.to_string().contains(says) => {}
            (Err(e), _) => wrong.push(format!("{name}: refused: {e}")),
            (Ok(_), Some((_, _, why))) => wrong.push(format!("{name}: loaded, expected {why}")),
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert_eq!(loaded, files.len() - REFUSED.len());
}

/// The files that were refused for one bad element load, each with a warning that names the
/// file and the element.
#[test]
fn one_bad_element_is_a_warning_that_names_the_file_and_the_element() {
    let dir = fetch_all();
    let cases = [
        (
            "icub_description/robots/icub.urdf",
            "<texture> without a filename",
        ),
        (
            "romeo_description/urdf/romeo_laas_small.urdf",
            "<texture> without a filename",
        ),
        (
            "alex_description/urdf/alex_psyonic_hands.urdf",
            "<mimic joint=\"index_q1\"> names no joint",
        ),
        (
            "z1_description/urdf/z1.urdf",
            "<group_state name=\"home\"> has no `group`",
        ),
    ];
    for (file, element) in cases {
        let path = dir.join(file);
        let (_, warnings) = load(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        assert!(
            warnings
                .iter()
                .any(|w| w.contains(element) && w.contains(&stem)),
            "{file}: no warning naming {element}: {warnings:?}"
        );
    }
}

/// Binary STL files whose header begins with `solid` (bolt, solo12, tiago_pro) are read by
/// their size: the arm's collision probes hold their hulls, as many as the links' collision
/// elements.
#[test]
fn binary_stl_files_with_a_solid_header_give_their_hulls() {
    let dir = fetch_all();
    let path = dir.join("bolt_description/robots/bolt.urdf");
    let model = RobotModel::load(&path, &PackagePaths::default()).unwrap();
    let meshes = model
        .robot
        .links
        .iter()
        .flat_map(|l| &l.collision)
        .filter(|c| matches!(c.geometry, urdf_rs::Geometry::Mesh { .. }))
        .count();
    let solid_headed = model
        .robot
        .links
        .iter()
        .flat_map(|l| &l.collision)
        .filter(|c| match &c.geometry {
            urdf_rs::Geometry::Mesh { filename, .. } => filename.contains("pathint-stl"),
            _ => false,
        })
        .count();
    assert!(solid_headed > 0, "bolt has binary STLs headed `solid`");
    let collisions: usize = model.robot.links.iter().map(|l| l.collision.len()).sum();
    let arm = UrdfArm::new(model, ArmOptions::default()).unwrap();
    assert!(meshes > 0);
    assert_eq!(
        arm.probe_links().len(),
        collisions,
        "every collision element became a probe"
    );
}

/// The Unitree Z1 runs with the SRDF its package ships (its group states name no group):
/// from its `arm_up` state.
#[test]
fn the_z1_runs_with_its_srdf_as_shipped() {
    let dir = fetch_all();
    let urdf = dir.join("z1_description/urdf/z1.urdf");
    let scenario = write_temp(
        "z1_reach.toml",
        &format!(
            r#"name = "z1_reach"
[plant]
type = "urdf"
urdf = "{}"
control = "velocity"
start = "arm_up"
locked = ["jointGripper"]
[noise]
nu = 0.01
lambda = 0.01
[task]
duration = 0.2
dt = 0.02
terminal_cost = {{ type = "reach", link = "gripperStator", target = [0.3, 0.0, 0.3], weight = 10.0 }}
[controller]
samples = 16
"#,
            urdf.display()
        ),
    );
    let out = pathint(&["run", &scenario, "--episodes", "1", "--json"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("<group_state name=\"arm_up\"> has no `group`"),
        "{stderr}"
    );
    let report = json(&out);
    assert_eq!(report["episodes"][0]["survived"], true, "{report}");
}
