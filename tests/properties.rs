//! Property tests: scenario TOML and URDF XML as a careless user or a broken tool writes them.
//! A bundled-like scenario or a small arm's URDF gets one random mutation (a value replaced by
//! a hostile one: NaN, infinities, negatives, zeros, 1e308, empty, a wrong type; a line or an
//! attribute deleted; deep nesting), then is loaded and, if it loads, estimated with a few
//! rollouts. Whatever the input, the outcome is `Ok` or an input error with a message (the
//! command line's exit 2), never a panic and never a NaN in an estimate. Cases per run:
//! `PROPTEST_CASES` (default 1000 per test, 2000 in all); `cargo test --release --test
//! properties -- --ignored` runs 20000 of each.

mod common;
use common::{cases, runner};
use pathint::controller::Controller;
use pathint::error::Error;
use pathint::scenario::Scenario;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

/// Values that have broken parsers and numerics elsewhere.
const HOSTILE: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "0",
    "-0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "99999999999999999999",
    "\"\"",
    "\"nan\"",
    "[]",
    "[nan, nan, nan]",
    "[1e308, -1e308, 0]",
    "{}",
    "true",
    "\"box\"",
    "[[1, 2], [3]]",
];

const XML_HOSTILE: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-1",
    "0",
    "0 0 0",
    "nan nan nan",
    "1e308 1e308 1e308",
    "-1e308",
    "",
    "abc",
    "1 2",
    "1e-320",
    "package://",
    "../../../../etc/passwd",
];

fn scratch() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("properties");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A two-joint arm of boxes, with one mesh link, a mimic-free chain and limits.
const ARM: &str = r#"<?xml version="1.0"?>
<robot name="boxes">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
  </link>
  <link name="upper">
    <inertial><origin xyz="0 0 0.3" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0.2 0.3" rpy="0 0 0"/><geometry><cylinder radius="0.02" length="0.3"/></geometry></collision>
    <visual><geometry><sphere radius="0.03"/></geometry><material name="grey"><color rgba="0.5 0.5 0.5 1"/></material></visual>
  </link>
  <link name="tip">
    <inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0.45"/><geometry><box size="0.04 0.04 0.04"/></geometry></collision>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="tip"/><origin xyz="0 0 0.6"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/>
  </joint>
</robot>
"#;

const ARM_SCENARIO: &str = r#"name = "boxes"
[plant]
type = "urdf"
urdf = "robot.urdf"
control = "torque"
start = { shoulder = 0.1, elbow = 0.2 }
gravity = [0.0, 0.0, -9.81]
self_collision = "kill"
joint_limits = "kill"
[noise]
nu = 0.01
lambda = 0.001
[task]
duration = 0.06
dt = 0.02
terminal_cost = { type = "reach", link = "tip", target = [0.0, 0.3, 0.5], weight = 10.0 }
[[obstacle]]
shape = "ball"
center = [0.5, 0.5, 0.5]
radius = 0.05
[controller]
samples = 4
seed = 3
"#;

const SLIT_SCENARIO: &str = r#"name = "slit"
[plant]
type = "point_mass"
radius = 0.01
control = "velocity"
actuated = ["y"]
drift = [1.0, 0.0, 0.0]
start = [0.0, 0.5, 0.0]
[noise]
nu = 1.0
lambda = 0.1
[task]
duration = 0.2
dt = 0.02
terminal_cost = { type = "quadratic", axes = ["y"], target = [0.0], weight = 1.0 }
running_cost = [{ type = "quadratic", axes = ["y"], target = [0.0], weight = 0.1 }]
[[obstacle]]
shape = "box"
center = [0.1, -5.0, 0.0]
half_extents = [0.005, 4.0, 1000.0]
[[potential]]
shape = "capsule"
center = [0.1, 2.0, 0.0]
half_height = 0.5
radius = 0.2
axis = "z"
rate = 3.0
[controller]
samples = 6
sampler = "adaptive"
iterations = 2
seed = 1
"#;

/// One mutation of a TOML text: a value replaced, a line deleted or a nested array inserted.
#[derive(Clone, Debug)]
enum TomlEdit {
    Replace { line: usize, value: usize },
    Delete { line: usize },
    Nest { depth: usize },
}

fn toml_edit() -> impl Strategy<Value = TomlEdit> {
    prop_oneof![
        6 => (0..64usize, 0..HOSTILE.len()).prop_map(|(line, value)| TomlEdit::Replace { line, value }),
        2 => (0..64usize).prop_map(|line| TomlEdit::Delete { line }),
        1 => (1..3000usize).prop_map(|depth| TomlEdit::Nest { depth }),
    ]
}

fn apply_toml(text: &str, edit: &TomlEdit) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let assignments: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].contains(" = "))
        .collect();
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    match *edit {
        TomlEdit::Replace { line, value } => {
            let i = assignments[line % assignments.len()];
            let key = lines[i].split(" = ").next().unwrap();
            out[i] = format!("{key} = {}", HOSTILE[value]);
        }
        TomlEdit::Delete { line } => {
            out.remove(line % lines.len());
        }
        TomlEdit::Nest { depth } => {
            let nested = format!("{}1{}", "[".repeat(depth), "]".repeat(depth));
            // Under [plant], where a nested array is an unknown or mistyped value.
            let at = lines.iter().position(|l| *l == "[plant]").unwrap() + 1;
            out.insert(at, format!("start = {nested}"));
        }
    }
    out.join("\n") + "\n"
}

/// One mutation of the URDF: an attribute value replaced, an attribute or a line deleted,
/// or the robot wrapped in nested elements.
#[derive(Clone, Debug)]
enum XmlEdit {
    Replace { attribute: usize, value: usize },
    DeleteAttribute { attribute: usize },
    DeleteLine { line: usize },
    Nest { depth: usize },
}

fn xml_edit() -> impl Strategy<Value = XmlEdit> {
    prop_oneof![
        6 => (0..128usize, 0..XML_HOSTILE.len())
            .prop_map(|(attribute, value)| XmlEdit::Replace { attribute, value }),
        2 => (0..128usize).prop_map(|attribute| XmlEdit::DeleteAttribute { attribute }),
        2 => (0..64usize).prop_map(|line| XmlEdit::DeleteLine { line }),
        1 => (1..3000usize).prop_map(|depth| XmlEdit::Nest { depth }),
    ]
}

/// Byte ranges of every `name="value"` attribute and of its value.
fn attributes(text: &str) -> Vec<(std::ops::Range<usize>, std::ops::Range<usize>)> {
    let mut found = Vec::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    while let Some(q) = text[i..].find("=\"") {
        let eq = i + q;
        let start = text[..eq]
            .rfind(|c: char| c.is_whitespace())
            .map_or(eq, |s| s + 1);
        let open = eq + 2;
        let Some(len) = text[open..].find('"') else {
            break;
        };
        found.push((start..open + len + 1, open..open + len));
        i = open + len + 1;
        debug_assert!(i <= bytes.len());
    }
    found
}

fn apply_xml(text: &str, edit: &XmlEdit) -> String {
    let attrs = attributes(text);
    match *edit {
        XmlEdit::Replace { attribute, value } => {
            let (_, v) = attrs[attribute % attrs.len()].clone();
            format!(
                "{}{}{}",
                &text[..v.start],
                XML_HOSTILE[value],
                &text[v.end..]
            )
        }
        XmlEdit::DeleteAttribute { attribute } => {
            let (whole, _) = attrs[attribute % attrs.len()].clone();
            format!("{}{}", &text[..whole.start], &text[whole.end..])
        }
        XmlEdit::DeleteLine { line } => {
            let mut lines: Vec<&str> = text.lines().collect();
            lines.remove(line % lines.len());
            lines.join("\n")
        }
        XmlEdit::Nest { depth } => {
            let at = text.find("<link").unwrap();
            format!(
                "{}{}{}{}",
                &text[..at],
                "<group>".repeat(depth),
                "</group>".repeat(depth),
                &text[at..]
            )
        }
    }
}

/// Loads and, when that succeeds, estimates: Ok, or an input error with a message.
fn load_and_estimate(text: &str, path: &Path) -> Result<(), String> {
    // Some(why) when an estimate came back with a NaN in it.
    let outcome = (|| -> pathint::error::Result<Option<String>> {
        let scenario = Scenario::parse(text, path)?;
        let start = scenario.start_state(None);
        let estimate = if scenario.is_point_mass() {
            Controller::new(scenario.point_mass_problem()?, scenario.settings.clone())?
                .estimate(&start, 0.0)?
                .estimate
        } else {
            Controller::new(scenario.arm_problem()?, scenario.settings.clone())?
                .estimate(&start, 0.0)?
                .estimate
        };
        // An estimate is finite or, when every rollout died, J = inf with psi = 0.
        let fine = !estimate.cost_to_go.is_nan()
            && !estimate.log_psi.is_nan()
            && estimate.control.iter().all(|u| u.is_finite());
        Ok((!fine).then(|| format!("NaN in the estimate: {estimate:?}")))
    })();
    match outcome {
        Ok(None) => Ok(()),
        Ok(Some(why)) => Err(why),
        Err(e) if e.to_string().trim().is_empty() => Err("an error without a message".into()),
        Err(Error::Input(_)) | Err(Error::Io { .. }) => Ok(()),
        Err(e) => Err(format!("not an input error: {e}")),
    }
}

fn scenarios_never_panic(cases: u32) {
    let dir = scratch();
    std::fs::write(dir.join("robot.urdf"), ARM).unwrap();
    let path = dir.join("mutated.toml");
    let mut runner = runner(cases);
    runner
        .run(&(any::<bool>(), toml_edit()), |(arm, edit)| {
            let base = if arm { ARM_SCENARIO } else { SLIT_SCENARIO };
            let text = apply_toml(base, &edit);
            prop_assert_eq!(load_and_estimate(&text, &path), Ok(()), "{}", text);
            Ok(())
        })
        .unwrap();
    eprintln!("scenario mutations: {cases} cases");
}

fn urdfs_never_panic(cases: u32) {
    let mut runner = runner(cases);
    let dir = scratch().join("urdf");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mutated.toml");
    runner
        .run(&xml_edit(), |edit| {
            let urdf = apply_xml(ARM, &edit);
            // One file per case would be slow: the scenario reads `robot.urdf` next to it.
            std::fs::write(dir.join("robot.urdf"), &urdf).unwrap();
            prop_assert_eq!(load_and_estimate(ARM_SCENARIO, &path), Ok(()), "{}", urdf);
            Ok(())
        })
        .unwrap();
    eprintln!("URDF mutations: {cases} cases");
}

#[test]
fn mutated_scenarios_load_or_fail_with_a_message() {
    scenarios_never_panic(cases(1000));
}

#[test]
fn mutated_urdfs_load_or_fail_with_a_message() {
    urdfs_never_panic(cases(1000));
}

/// The longer run: 20000 mutations of each.
#[test]
#[ignore]
fn many_mutations_never_panic() {
    scenarios_never_panic(20000);
    urdfs_never_panic(20000);
}

#[test]
fn the_mutations_do_what_they_say() {
    let t = apply_toml(SLIT_SCENARIO, &TomlEdit::Replace { line: 1, value: 0 });
    assert!(t.contains("type = nan"), "{t}");
    let x = apply_xml(
        ARM,
        &XmlEdit::Replace {
            attribute: 0,
            value: 1,
        },
    );
    assert!(x.contains("<?xml version=\"-nan\""), "{x}");
    let x = apply_xml(ARM, &XmlEdit::DeleteAttribute { attribute: 1 });
    assert!(x.starts_with("<?xml version=\"1.0\"?>\n<robot >"), "{x}");
    assert_eq!(attributes(ARM).len(), ARM.matches("=\"").count());
}
