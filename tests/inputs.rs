//! Robot files and numbers as users bring them: relative paths, missing visual meshes, a start
//! in self-contact, requests too large for memory, states beyond what Rapier computes in. Each
//! is a clear outcome (exit 0 with a warning, or exit 2 with a message), never a panic or a
//! dead episode reported as a result.

mod common;
use common::pathint;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("inputs")
        .join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A two-joint arm whose links are boxes; `visual` goes inside the tip link, `tip_z` places the
/// tip's box (0.45: clear of the base; 0: inside it).
fn arm_urdf(visual: &str, tip_z: f64) -> String {
    format!(
        r#"<?xml version="1.0"?>
<robot name="boxes">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  </link>
  <link name="upper">
    <inertial><origin xyz="0 0 0.3"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0.2 0.3"/><geometry><box size="0.04 0.04 0.04"/></geometry></collision>
  </link>
  <link name="tip">
    <inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 {tip_z}"/><geometry><box size="0.04 0.04 0.04"/></geometry></collision>
    {visual}
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="tip"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/>
  </joint>
</robot>"#
    )
}

fn scenario_for(dir: &Path, urdf: &str) -> PathBuf {
    std::fs::write(dir.join("robot.urdf"), urdf).unwrap();
    let scenario = dir.join("reach.toml");
    std::fs::write(
        &scenario,
        r#"name = "boxes"
[plant]
type = "urdf"
urdf = "robot.urdf"
control = "velocity"
[noise]
nu = 0.01
lambda = 0.001
[task]
duration = 0.1
dt = 0.02
terminal_cost = { type = "reach", link = "tip", target = [0.0, 0.0, 0.3], weight = 10.0 }
[controller]
samples = 16
"#,
    )
    .unwrap();
    scenario
}

/// `cd` into the URDF's folder and name it alone: its `package://` meshes are still found
/// (the package search starts from the canonical path).
#[test]
fn a_urdf_named_relative_to_the_working_directory_finds_its_package() {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/urdf/layout_b/bravo_description/urdf");
    let out = Command::new(env!("CARGO_BIN_EXE_pathint"))
        .args(["inspect", "b.urdf"])
        .current_dir(&folder)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
}

/// A visual mesh that is not there: the robot loads and runs with a warning; writing a
/// recording (which draws it) is an input error that names it.
#[test]
fn missing_visual_meshes_matter_only_to_recordings() {
    let dir = scratch("visual");
    let visual = r#"<visual><geometry><mesh filename="package://nowhere_description/meshes/tip.stl"/></geometry></visual>"#;
    let scenario = scenario_for(&dir, &arm_urdf(visual, 0.45));
    let scenario = scenario.to_str().unwrap();
    let out = pathint(&["run", scenario, "--samples", "8"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("nowhere_description"),
        "{}",
        stderr(&out)
    );
    let rrd = dir.join("run.rrd");
    let out = pathint(&[
        "run",
        scenario,
        "--samples",
        "8",
        "--record",
        rrd.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("nowhere_description") && stderr(&out).contains("recording"),
        "{}",
        stderr(&out)
    );
    assert!(!stderr(&out).contains("panicked"));
}

/// An arm whose start has two links in contact: `run` and `estimate` exit 2 naming both links
/// and the way out, instead of reporting an episode that was dead before it began.
#[test]
fn a_start_in_self_contact_is_an_input_error_naming_both_links() {
    let dir = scratch("contact");
    let scenario = scenario_for(&dir, &arm_urdf("", 0.0));
    let scenario = scenario.to_str().unwrap();
    for command in ["run", "estimate"] {
        let out = pathint(&[command, scenario]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{command}: {err}");
        assert!(
            err.contains("`base`")
                && err.contains("`tip`")
                && err.contains("self_collision_ignore"),
            "{command}: {err}"
        );
    }
    // Declared as touching by design, the same start is valid.
    let text = std::fs::read_to_string(scenario).unwrap().replace(
        "control = \"velocity\"",
        "control = \"velocity\"\nself_collision_ignore = [[\"base\", \"tip\"]]",
    );
    std::fs::write(scenario, text).unwrap();
    let out = pathint(&["estimate", scenario]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
}

/// 300 million rollouts are refused before anything is allocated, with what to lower.
#[test]
fn a_request_too_large_for_memory_is_refused_at_once() {
    for command in ["estimate", "run"] {
        let out = pathint(&[
            command,
            "scenarios/double_slit.toml",
            "--samples",
            "300000000",
        ]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{command}: {err}");
        assert!(err.contains("memory") && err.contains("samples"), "{err}");
    }
}

/// Beyond the f32 range the error says so; large values that fit are reported readably (the
/// end cost at y = 1e30 is about 5e59: printed in scientific notation, not as sixty digits).
#[test]
fn numbers_beyond_f32_are_named_and_large_ones_print_readably() {
    let out = pathint(&[
        "estimate",
        "scenarios/double_slit.toml",
        "--start",
        "0,1e39,0",
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("f32") && err.contains("`y`"), "{err}");
    let out = pathint(&[
        "estimate",
        "scenarios/double_slit.toml",
        "--start",
        "0,1e30,0",
        "--sampler",
        "naive",
        "--samples",
        "10",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let cost = text
        .lines()
        .find(|l| l.starts_with("cost_to_go"))
        .expect("a cost line");
    assert!(cost.contains("e59") && cost.len() < 60, "{cost}");
}

/// The robot's SRDF, found in its package's `srdf/` folder: its `disable_collisions` make a
/// start with two links in contact valid, `plant.start = "NAME"` takes a group state, a pair
/// naming a link the robot does not have is a warning, and `srdf = false` turns it off (the
/// contact is then the input error it is without the file).
#[test]
fn the_srdf_declares_contacts_and_named_starts() {
    let dir = scratch("srdf");
    std::fs::create_dir_all(dir.join("pkg/urdf")).unwrap();
    std::fs::create_dir_all(dir.join("pkg/srdf")).unwrap();
    std::fs::write(dir.join("pkg/urdf/robot.urdf"), arm_urdf("", 0.0)).unwrap();
    std::fs::write(
        dir.join("pkg/srdf/robot.srdf"),
        r#"<?xml version="1.0"?>
<robot name="boxes">
  <group name="arm"><joint name="shoulder"/><joint name="elbow"/></group>
  <group_state name="home" group="arm">
    <joint name="shoulder" value="0.5"/><joint name="elbow" value="-0.25"/>
  </group_state>
  <disable_collisions link1="base" link2="tip" reason="Default"/>
  <disable_collisions link1="base" link2="gripper" reason="Never"/>
</robot>"#,
    )
    .unwrap();
    let scenario = scenario_for(&dir, &arm_urdf("", 0.0));
    let text = std::fs::read_to_string(&scenario).unwrap().replace(
        "urdf = \"robot.urdf\"",
        "urdf = \"pkg/urdf/robot.urdf\"\nstart = \"home\"",
    );
    std::fs::write(&scenario, &text).unwrap();
    let path = scenario.to_str().unwrap();

    let out = pathint(&["estimate", path, "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("`gripper` is not a link"),
        "{}",
        stderr(&out)
    );
    let report = common::json(&out);
    assert_eq!(report["state"], serde_json::json!([0.5, -0.25]));

    // `--q` replaces the named joints of the start and keeps the others.
    let out = pathint(&["estimate", path, "--json", "--q", "elbow=0.125"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(common::json(&out)["state"], serde_json::json!([0.5, 0.125]));
    for (q, says) in [
        ("wrist=1", "`wrist` is not a degree of freedom"),
        ("elbow=abc", "not a number"),
        ("elbow", "NAME=VALUE"),
    ] {
        let out = pathint(&["estimate", path, "--q", q]);
        assert_eq!(out.status.code(), Some(2), "{q}: {}", stderr(&out));
        assert!(stderr(&out).contains(says), "{q}: {}", stderr(&out));
    }
    let out = pathint(&["estimate", "scenarios/double_slit.toml", "--q", "x=1"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--start"), "{}", stderr(&out));

    let unknown = text.replace("start = \"home\"", "start = \"away\"");
    std::fs::write(&scenario, unknown).unwrap();
    let out = pathint(&["estimate", path]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no group state `away`") && stderr(&out).contains("home"),
        "{}",
        stderr(&out)
    );

    let off = text.replace("start = \"home\"", "srdf = false");
    std::fs::write(&scenario, off).unwrap();
    let out = pathint(&["estimate", path]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("`base` and `tip` touch") && stderr(&out).contains("plant.srdf"),
        "{}",
        stderr(&out)
    );
}

/// The URDF's limits are the drives': in torque control the joints receive at most
/// `<limit effort>`, in velocity control at most `<limit velocity>`, and `run` reports what
/// was asked of them. With an effort limit of 1 mN m and torque noise of `sqrt(nu / dt)` =
/// 0.7 N m per step, the inputs asked are hundreds of times the limit (peak effort), while
/// the arm, driven by 1 mN m at most for 0.1 s, barely moves (each link has 0.01 kg m^2 or
/// more about its axis: 1e-3 / 1e-2 * 0.1 = 0.01 rad/s at most, 0.5% of the 2 rad/s limit;
/// unclipped it would move at up to 0.7 * 0.1 / 0.01 = 7 rad/s). With a velocity limit of
/// 0.05 rad/s and velocity noise of 0.7 rad/s, the joints move at no more than 0.05 rad/s.
/// An acceleration has no drive limit: nothing is reported.
#[test]
fn the_drives_deliver_no_more_than_the_urdf_limits_and_run_reports_what_was_asked() {
    for control in ["velocity", "acceleration", "torque"] {
        let dir = scratch(&format!("limits_{control}"));
        let mut urdf = arm_urdf("", 0.45).replace("effort=\"10\"", "effort=\"0.001\"");
        if control == "velocity" {
            urdf = urdf.replace("velocity=\"2\"", "velocity=\"0.05\"");
        }
        let scenario = scenario_for(&dir, &urdf);
        let text = std::fs::read_to_string(&scenario).unwrap();
        let text = text.replace(
            "control = \"velocity\"",
            &format!("control = \"{control}\"\ngravity = [0, 0, 0]"),
        );
        std::fs::write(&scenario, text).unwrap();
        let out = pathint(&[
            "run",
            scenario.to_str().unwrap(),
            "--episodes",
            "1",
            "--sampler",
            "naive",
            "--json",
        ]);
        let report = common::json(&out);
        let episode = &report["episodes"][0];
        let speed = episode["peak_speed_fraction"].as_f64().expect("a speed");
        assert!(
            episode["mean_squared_jerk"].as_f64().is_some(),
            "{control}: {episode}"
        );
        match control {
            "torque" | "velocity" => {
                let asked = episode["peak_effort_fraction"].as_f64().expect("an effort");
                let floor = if control == "torque" { 100.0 } else { 5.0 };
                assert!(asked > floor, "{control}: asked {asked}");
                let summary = report["summary"]["peak_effort_fraction"].as_f64();
                assert_eq!(summary, Some(asked));
                let ceiling = if control == "torque" {
                    0.005
                } else {
                    1.0 + 1e-6
                };
                assert!(speed <= ceiling, "{control}: speed fraction {speed}");
            }
            _ => assert!(episode.get("peak_effort_fraction").is_none(), "{episode}"),
        }
    }
}
