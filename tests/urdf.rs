//! URDF arms: forward kinematics against an independent computation, the loader on files as
//! found in the field, bad input, and the multibody's dynamics against closed forms.

mod common;
use common::pathint;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pathint::plant::Plant;
use pathint::plant::{ArmControl, ArmOptions, PlantState, RolloutBatch, Transition, UrdfArm};
use pathint::urdf::{PackagePaths, RobotModel};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// World pose of `link` from the URDF text alone: the product of each joint's origin
/// (translation, then fixed-axis roll-pitch-yaw) and its motion about or along its axis.
fn reference_pose(robot: &urdf_rs::Robot, link: &str, q: &dyn Fn(&str) -> f64) -> Isometry3<f64> {
    let parent_joint = |l: &str| robot.joints.iter().find(|j| j.child.link == l);
    let mut chain = Vec::new();
    let mut at = link.to_string();
    while let Some(j) = parent_joint(&at) {
        chain.push(j);
        at = j.parent.link.clone();
    }
    let mut pose = Isometry3::identity();
    for j in chain.iter().rev() {
        let [x, y, z] = j.origin.xyz.0;
        let [r, p, yaw] = j.origin.rpy.0;
        let origin = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, yaw),
        );
        let axis = Vector3::from(j.axis.xyz.0).normalize();
        let value = match &j.mimic {
            Some(m) => m.multiplier.unwrap_or(1.0) * q(&m.joint) + m.offset.unwrap_or(0.0),
            None => q(&j.name),
        };
        let motion = match j.joint_type {
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_scaled_axis(axis * value),
            ),
            urdf_rs::JointType::Prismatic => {
                Isometry3::from_parts(Translation3::from(axis * value), UnitQuaternion::identity())
            }
            _ => Isometry3::identity(),
        };
        pose = pose * origin * motion;
    }
    pose
}

fn load(path: &Path) -> RobotModel {
    RobotModel::load(path, &PackagePaths::default()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn forward_kinematics_of_every_bundled_robot_match_the_urdf_to_1e_5_m() {
    let robots = [
        "robots/planar_2link/planar_2link.urdf",
        "robots/planar_3link/planar_3link.urdf",
        "robots/arm7_description/urdf/arm7.urdf",
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for file in robots {
        let path = repo(file);
        let text = std::fs::read_to_string(&path).unwrap();
        let robot = urdf_rs::read_from_string(&text).unwrap();
        let arm = UrdfArm::new(load(&path), ArmOptions::default()).unwrap();
        let mut worst = 0.0f64;
        for _ in 0..50 {
            // Random values inside the limits (outside them for the arm7's joint 4 at 0 is
            // covered by inspect's warning test).
            let q: Vec<(String, f64)> = arm
                .model()
                .joints
                .iter()
                .filter(|j| j.is_dof())
                .map(|j| {
                    let (lo, hi) = j.limits.unwrap_or((-3.0, 3.0));
                    (j.name.clone(), rng.random_range(lo..hi))
                })
                .collect();
            let state = arm.state_at(&q).unwrap();
            let poses = arm.link_poses(&state);
            let value = |name: &str| q.iter().find(|(n, _)| n == name).map_or(0.0, |(_, v)| *v);
            for (l, name) in arm.model().links.iter().enumerate() {
                let want = reference_pose(&robot, name, &value);
                let got = poses[l].translation;
                let err = (Vector3::new(got.x as f64, got.y as f64, got.z as f64)
                    - want.translation.vector)
                    .norm();
                worst = worst.max(err);
                let r = poses[l].rotation;
                let got_r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    r.w as f64, r.x as f64, r.y as f64, r.z as f64,
                ));
                assert!(got_r.angle_to(&want.rotation) < 1e-5, "{file}: {name}");
            }
        }
        assert!(worst < 1e-5, "{file}: position error {worst} m");
    }
}

#[derive(serde::Deserialize)]
struct Manifest {
    case: Vec<Case>,
}

#[derive(serde::Deserialize)]
struct Case {
    file: String,
    #[serde(default)]
    package_paths: Vec<String>,
    #[serde(default)]
    template: bool,
    dof: Option<usize>,
    links: Option<usize>,
    error: Option<String>,
    why: String,
}

#[test]
fn field_urdfs_load_with_the_right_dof_or_fail_clearly() {
    let dir = repo("tests/data/urdf");
    let manifest: Manifest =
        toml::from_str(&std::fs::read_to_string(dir.join("manifest.toml")).unwrap()).unwrap();
    assert!(manifest.case.len() >= 15);
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("urdf");
    std::fs::create_dir_all(&tmp).unwrap();
    for case in &manifest.case {
        let mut path = dir.join(&case.file);
        if case.template {
            let folder = path.parent().unwrap().canonicalize().unwrap();
            let text = std::fs::read_to_string(&path).unwrap();
            let text = text.replace("@DIR@", folder.to_str().unwrap());
            path = tmp.join(Path::new(&case.file).file_stem().unwrap());
            std::fs::write(&path, text).unwrap();
        }
        let packages = PackagePaths {
            explicit: case.package_paths.iter().map(|p| dir.join(p)).collect(),
            ros: Vec::new(),
        };
        let loaded = RobotModel::load(&path, &packages).and_then(|m| {
            let dof = m.joints.iter().filter(|j| j.is_dof()).count();
            let links = m.links.len();
            // The multibody must build too.
            UrdfArm::new(m, ArmOptions::default()).map(|arm| (dof, links, arm))
        });
        match (&case.error, loaded) {
            (None, Ok((dof, links, arm))) => {
                assert_eq!(Some(dof), case.dof, "{}: {}", case.file, case.why);
                assert_eq!(Some(links), case.links, "{}: {}", case.file, case.why);
                assert_eq!(arm.dof_names().len(), dof);
                // Every collision shape became a probe (meshes are never dropped).
                let collisions: usize = arm
                    .model()
                    .robot
                    .links
                    .iter()
                    .map(|l| l.collision.len())
                    .sum();
                assert!(arm.probes().len() >= collisions, "{}", case.file);
            }
            (None, Err(e)) => panic!("{}: {} ({})", case.file, e, case.why),
            (Some(needle), Ok(_)) => {
                panic!("{}: loaded, expected an error with `{needle}`", case.file)
            }
            (Some(needle), Err(e)) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(needle.as_str()),
                    "{}: `{msg}` lacks `{needle}`",
                    case.file
                );
            }
        }
    }
}

#[test]
fn mimic_joints_follow_their_leader() {
    let arm = UrdfArm::new(
        load(&repo("tests/data/urdf/mimic.urdf")),
        ArmOptions::default(),
    )
    .unwrap();
    let model = arm.model();
    let at = |q: f64| {
        let poses = arm.link_poses(&arm.state_at(&[("finger_joint1".into(), q)]).unwrap());
        let p = |name: &str| poses[model.link_index(name).unwrap()].translation;
        (p("left_finger"), p("right_finger"))
    };
    let (l0, r0) = at(0.0);
    let (l1, r1) = at(0.03);
    // The leader moved 0.03 along its axis, and the follower (multiplier 1) by as much.
    assert!(((l1 - l0).length() - 0.03).abs() < 1e-6, "{l0:?} {l1:?}");
    assert!(((r1 - r0).length() - 0.03).abs() < 1e-6, "{r0:?} {r1:?}");
}

#[test]
fn inspect_reports_the_pose_of_a_merged_frame_and_warns_outside_limits() {
    let out = pathint(&[
        "inspect",
        "robots/planar_2link/planar_2link.urdf",
        "--q",
        "joint1=0.5,joint2=3.0",
        "--link",
        "tool0",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Hand-derived planar formula; joint2 = 3.0 is past its limit 2.8 and used as given.
    let (a, b) = (0.5f64, 0.5f64 + 3.0);
    let x = 0.5 * a.cos() + 0.4 * b.cos();
    let y = 0.5 * a.sin() + 0.4 * b.sin();
    let p = &v["position"];
    assert!((p[0].as_f64().unwrap() - x).abs() < 1e-5);
    assert!((p[1].as_f64().unwrap() - y).abs() < 1e-5);
    assert!((p[2].as_f64().unwrap() - 0.05).abs() < 1e-5);
    assert_eq!(v["link"], "tool0");
    assert!((v["mass"].as_f64().unwrap() - 2.8).abs() < 1e-9);
    let joints = v["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 3);
    assert_eq!(joints[2]["type"], "fixed");
    assert_eq!(joints[2]["actuated"], false);
    assert_eq!(joints[0]["lower"], -2.8);
    let qz = v["rotation"][2].as_f64().unwrap();
    assert!((qz - (b / 2.0).sin()).abs() < 1e-5);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("joint2") && err.contains("outside its limits"),
        "{err}"
    );
}

/// Without `--link` and `--q`, `inspect` reports the tool frame (the arm7's `arm7_tcp`, on
/// fixed joints past its seventh hinge) at the default pose, whose
/// joint4 sits at its upper limit -0.0698 since 0 is outside [-3.07, -0.0698]: no warning.
#[test]
fn inspect_defaults_to_the_tool_frame_at_a_pose_inside_the_limits() {
    let out = pathint(&[
        "inspect",
        "robots/arm7_description/urdf/arm7.urdf",
        "--json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("warning"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["link"], "arm7_tcp");
    let joint4 = v["joints"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["name"] == "joint4")
        .expect("joint4");
    let upper = joint4["upper"].as_f64().unwrap();
    assert!(upper < 0.0, "{joint4}");
    let q = v["q"].as_array().unwrap();
    let q4 = q.iter().find(|p| p[0] == "joint4").expect("joint4's value");
    assert_eq!(q4[1].as_f64().unwrap(), upper, "{q:?}");
}

/// `--q STATE` on a robot without an SRDF, or mixed with joint values, is an input error
/// that says what to give instead.
#[test]
fn inspect_refuses_a_group_state_it_cannot_find() {
    let urdf = "robots/arm7_description/urdf/arm7.urdf";
    for (args, needle) in [
        (vec!["--q", "home"], "--srdf FILE"),
        (vec!["--q", "home,joint1=0.1"], "stands alone"),
        (vec!["--q", "home,ready"], "2 group states"),
    ] {
        let out = pathint(&[vec!["inspect", urdf], args.clone()].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn bad_robot_files_are_input_errors() {
    for (file, needle) in [
        ("tests/data/urdf/bad/not_xml.urdf", "not XML"),
        ("tests/data/urdf/bad/missing_link.urdf", "forearm_link"),
        ("tests/data/urdf/bad/loop.urdf", "kinematic loop"),
        (
            "tests/data/urdf/bad/mesh_not_mesh.urdf",
            "not a readable mesh",
        ),
        ("tests/data/urdf/bad/missing_mesh.urdf", "looked in"),
        ("tests/data/urdf/no_such_file.urdf", "no_such_file.urdf"),
    ] {
        let out = pathint(&["inspect", file]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(needle), "{file}: {err}");
        assert!(!err.contains("panicked"), "{file}: {err}");
    }
    let out = pathint(&[
        "inspect",
        "robots/planar_2link/planar_2link.urdf",
        "--link",
        "nope",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = pathint(&[
        "inspect",
        "robots/planar_2link/planar_2link.urdf",
        "--q",
        "joint9=1",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

/// A single link on a revolute joint about y through the origin: a 1 kg box 0.1 x 0.1 x 0.4
/// with its centre 0.3 below the axis.
fn pendulum(dir: &Path) -> PathBuf {
    let urdf = r#"<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <link name="bob">
    <inertial>
      <origin xyz="0 0 -0.3"/>
      <mass value="1"/>
      <inertia ixx="0.014166666666666666" ixy="0" ixz="0" iyy="0.014166666666666666" iyz="0" izz="0.0016666666666666668"/>
    </inertial>
  </link>
  <joint name="hinge" type="continuous">
    <parent link="base"/>
    <child link="bob"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>"#;
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("pendulum.urdf");
    std::fs::write(&path, urdf).unwrap();
    path
}

/// Inertia about the hinge: I_c + m d^2.
const PENDULUM_I: f64 = 0.014166666666666666 + 1.0 * 0.3 * 0.3;

#[test]
fn a_constant_torque_gives_qd_equal_tau_over_i_t() {
    let path = pendulum(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("torque"));
    let arm = UrdfArm::new(
        load(&path),
        ArmOptions {
            control: ArmControl::Torque,
            gravity: [0.0; 3],
            ..ArmOptions::default()
        },
    )
    .unwrap();
    // Symplectic Euler puts q ahead of 1/2 a t^2 by a fraction 1/N after N steps: 400 here.
    let dt = 0.0025;
    let mut batch = arm.batch(1, dt);
    batch.restore(
        0,
        &PlantState {
            q: vec![0.0],
            v: vec![0.0],
        },
    );
    let tau = 0.5;
    let mut state = PlantState {
        q: vec![],
        v: vec![],
    };
    for _ in 0..400 {
        batch.apply(0, &[tau]);
        batch.step();
    }
    batch.read(0, &mut state);
    let t = 400.0 * dt;
    let want = tau / PENDULUM_I * t;
    assert!(
        (state.v[0] - want).abs() < 0.01 * want,
        "qd {} vs {want}",
        state.v[0]
    );
    let q_want = 0.5 * tau / PENDULUM_I * t * t;
    assert!(
        (state.q[0] - q_want).abs() < 0.01 * q_want,
        "q {} vs {q_want}",
        state.q[0]
    );
}

/// `nu = { acceleration = s }` is `s I^2` on a single hinge of inertia `I` (read from Rapier
/// to its 1% dynamics; gravity does not enter), and is refused where the input is a velocity.
#[test]
fn acceleration_noise_is_the_variance_times_the_inertia_squared() {
    let path = pendulum(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("acceleration_noise"));
    let state = PlantState {
        q: vec![0.3],
        v: vec![0.0],
    };
    for control in [ArmControl::Torque, ArmControl::Velocity] {
        let arm = UrdfArm::new(
            load(&path),
            ArmOptions {
                control,
                ..ArmOptions::default()
            },
        )
        .unwrap();
        let nu = pathint::plant::acceleration_noise(&arm, &state, 0.02, 0.03);
        if control == ArmControl::Velocity {
            assert!(nu.is_none(), "{nu:?}");
            continue;
        }
        let nu = nu.expect("a torque plant has an acceleration response");
        let want = 0.03 * PENDULUM_I * PENDULUM_I;
        assert!((nu[(0, 0)] - want).abs() < 0.02 * want, "{nu} vs {want}");
    }
    // A scenario that asks for it: a force-driven 2 kg ball gets s m^2 on each actuated axis,
    // and a velocity-driven arm gets a message, not a number in the wrong units.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("acceleration_noise");
    let ball = "name = \"ball\"\n[plant]\ntype = \"point_mass\"\nradius = 0.1\ncontrol = \"force\"\nmass = 2.0\n\
                actuated = [\"x\", \"y\"]\n[noise]\nnu = { acceleration = 0.5 }\nlambda = 1.0\n\
                [task]\nduration = 1.0\ndt = 0.1\n";
    let scenario = pathint::scenario::Scenario::parse(ball, &dir.join("ball.toml")).unwrap();
    let nu = scenario.noise.nu();
    for i in 0..2 {
        for j in 0..2 {
            let want = if i == j { 0.5 * 4.0 } else { 0.0 };
            // Rapier steps in f32: a velocity change of 0.05 m/s is read to about 1e-8, 2e-7
            // of itself; 1e-4 of the variance 2 is far above that and far below any error.
            assert!((nu[(i, j)] - want).abs() < 2e-4, "{nu}");
        }
    }
    let arm = format!(
        "name = \"hinge\"\n[plant]\ntype = \"urdf\"\nurdf = \"{}\"\ncontrol = \"velocity\"\n\
         [noise]\nnu = {{ acceleration = 0.5 }}\nlambda = 1.0\n[task]\nduration = 1.0\ndt = 0.1\n",
        path.display()
    );
    let err = pathint::scenario::Scenario::parse(&arm, &dir.join("arm.toml"))
        .err()
        .expect("velocity control has no acceleration noise")
        .to_string();
    assert!(
        err.contains("noise.nu") && err.contains("velocity"),
        "{err}"
    );
    let typo = ball.replace("acceleration", "accel");
    let err = pathint::scenario::Scenario::parse(&typo, &dir.join("typo.toml"))
        .err()
        .expect("an unknown key")
        .to_string();
    assert!(err.contains("{ acceleration = s }"), "{err}");
}

#[test]
fn a_pendulum_swings_with_the_period_of_theory() {
    let path = pendulum(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("period"));
    let arm = UrdfArm::new(load(&path), ArmOptions::default()).unwrap();
    let dt = 0.001;
    let mut batch = arm.batch(1, dt);
    // Small amplitude: the finite-amplitude correction (1 + theta0^2/16) is below 2e-4.
    batch.restore(
        0,
        &PlantState {
            q: vec![0.05],
            v: vec![0.0],
        },
    );
    let mut state = PlantState {
        q: vec![],
        v: vec![],
    };
    let mut crossings = Vec::new();
    let mut last = 0.05;
    for k in 1..=4000 {
        batch.apply(0, &[0.0]);
        batch.step();
        batch.read(0, &mut state);
        let q = state.q[0];
        if last > 0.0 && q <= 0.0 || last < 0.0 && q >= 0.0 {
            // Linear interpolation of the crossing time.
            crossings.push((k as f64 - q / (q - last)) * dt);
        }
        last = q;
    }
    assert!(crossings.len() >= 4, "{crossings:?}");
    let period =
        2.0 * (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    let theory = 2.0 * std::f64::consts::PI * (PENDULUM_I / (1.0 * 9.81 * 0.3)).sqrt();
    assert!(
        (period - theory).abs() < 0.01 * theory,
        "period {period} vs {theory}"
    );
}

fn arm7(control: ArmControl, limits: pathint::plant::LimitHandling) -> UrdfArm {
    UrdfArm::new(
        load(&repo("robots/arm7_description/urdf/arm7.urdf")),
        ArmOptions {
            control,
            limits,
            ..ArmOptions::default()
        },
    )
    .unwrap()
}

/// A plant lends the worlds earlier calls returned. A lent world has simulated other rollouts
/// (here: every replica driven hard for 20 steps, the one used next retired half-way), yet a
/// restored replica follows the same path to the bit as in a new world, in every control mode.
#[test]
fn a_reused_world_gives_the_same_rollout_as_a_new_one() {
    use pathint::plant::LimitHandling;
    for control in [
        ArmControl::Torque,
        ArmControl::Velocity,
        ArmControl::Acceleration,
    ] {
        let start = arm7(control, LimitHandling::Ignore)
            .state_at(&[("joint4".into(), -2.356), ("joint2".into(), -0.785)])
            .unwrap();
        let m = 7;
        let path = |batch: &mut <UrdfArm as Plant>::Batch| -> Vec<f64> {
            batch.restore(1, &start);
            for s in [0, 2, 3] {
                batch.retire(s);
            }
            let mut state = start.clone();
            let mut out = Vec::new();
            for k in 0..30 {
                let u: Vec<f64> = (0..m).map(|c| 0.3 * ((k * m + c) as f64).sin()).collect();
                batch.apply(1, &u);
                batch.step();
                batch.read(1, &mut state);
                out.extend(state.q.iter().chain(&state.v));
            }
            out
        };
        let reused = arm7(control, LimitHandling::Ignore);
        {
            let mut batch = reused.batch(4, 0.02);
            let mut rng = rand::rngs::StdRng::seed_from_u64(3);
            for s in 0..4 {
                batch.restore(s, &start);
            }
            for k in 0..20 {
                for s in 0..4 {
                    let u: Vec<f64> = (0..m).map(|_| rng.random_range(-5.0..5.0)).collect();
                    batch.apply(s, &u);
                }
                batch.step();
                if k == 10 {
                    batch.retire(1);
                }
            }
        }
        let again = path(&mut reused.batch(4, 0.02));
        let fresh = path(&mut arm7(control, LimitHandling::Ignore).batch(4, 0.02));
        assert_eq!(again, fresh, "{control:?}");
    }
}

/// Acceleration control is semi-implicit Euler on the commanded acceleration, as Rapier
/// integrates: after n steps from rest `v = a n dt` and `q = q0 + a dt^2 n (n + 1) / 2`;
/// gravity moves nothing (the joints follow their commands) and a replica at zero input keeps
/// its velocity.
#[test]
fn acceleration_control_integrates_the_commanded_joint_acceleration() {
    let arm = arm7(
        ArmControl::Acceleration,
        pathint::plant::LimitHandling::Ignore,
    );
    assert!(!arm.first_order());
    let dt = 0.02;
    let mut batch = arm.batch(2, dt);
    let start = arm.state_at(&[("joint4".into(), -2.356)]).unwrap();
    let moving = PlantState {
        q: start.q.clone(),
        v: vec![0.1, -0.2, 0.0, 0.3, 0.0, 0.0, -0.1],
    };
    batch.restore(0, &start);
    batch.restore(1, &moving);
    let a = [0.5, -0.2, 0.1, 0.3, -0.4, 0.2, 0.6];
    let n = 40;
    for _ in 0..n {
        batch.apply(0, &a);
        batch.apply(1, &[0.0; 7]);
        batch.step();
    }
    let mut state = PlantState {
        q: vec![],
        v: vec![],
    };
    batch.read(0, &mut state);
    let t = n as f64 * dt;
    for (i, a) in a.iter().enumerate() {
        let (v, q) = (a * t, start.q[i] + a * dt * dt * (n * (n + 1)) as f64 / 2.0);
        assert!(
            (state.v[i] - v).abs() < 1e-5,
            "joint {i}: v {} vs {v}",
            state.v[i]
        );
        assert!(
            (state.q[i] - q).abs() < 1e-4,
            "joint {i}: q {} vs {q}",
            state.q[i]
        );
    }
    batch.read(1, &mut state);
    for i in 0..7 {
        let q = moving.q[i] + moving.v[i] * t;
        assert!(
            (state.v[i] - moving.v[i]).abs() < 1e-6,
            "joint {i}: {}",
            state.v[i]
        );
        assert!(
            (state.q[i] - q).abs() < 1e-4,
            "joint {i}: q {} vs {q}",
            state.q[i]
        );
    }
}

/// The URDF's `<limit velocity>` (2 rad/s on arm7) is a killing set on the velocity state in
/// acceleration control, a potential with `joint_limits = { potential }`, and no part of
/// velocity control (whose velocity is the noisy input).
#[test]
fn speed_limits_kill_in_acceleration_control() {
    use pathint::plant::LimitHandling;
    let kill = arm7(ArmControl::Acceleration, LimitHandling::Kill);
    assert_eq!(kill.speed_limits(), vec![Some(2.0); 7]);
    let mut state = kill
        .state_at(&[("joint4".into(), -2.356), ("joint6".into(), 1.571)])
        .unwrap();
    let poses = kill.probe_poses_at(&state);
    state.v[2] = 1.99;
    assert!(!kill.forbidden(&Transition::still(&state, &poses)));
    state.v[2] = -2.01;
    let why = kill
        .forbidden_reason(&Transition::still(&state, &poses))
        .expect("too fast");
    assert!(
        why.contains("joint3") && why.contains("speed limit"),
        "{why}"
    );
    let potential = arm7(ArmControl::Acceleration, LimitHandling::Potential(5.0));
    assert!(!potential.forbidden(&Transition::still(&state, &poses)));
    assert_eq!(potential.penalty_rate(&state), 5.0);
    let velocity = arm7(ArmControl::Velocity, LimitHandling::Kill);
    assert!(!velocity.forbidden(&Transition::still(&state, &poses)));
    assert_eq!(velocity.speed_limits(), vec![Some(2.0); 7]);
    // The drives saturate at the URDF's velocity limits in velocity control, its efforts in
    // torque control; an acceleration has no drive limit.
    assert_eq!(velocity.input_limits(), vec![Some(2.0); 7]);
    let torque = arm7(ArmControl::Torque, LimitHandling::Kill);
    assert_eq!(torque.input_limits()[0], Some(87.0));
    assert_eq!(torque.input_limits()[6], Some(12.0));
    assert!(potential.input_limits().iter().all(Option::is_none));
}

/// Gravity compensation (torque control): every link receives `-m g` at its centre of mass,
/// whose joint-space image is `-G(q)`, so that with zero torques the arm holds any pose under
/// gravity (velocities stay 0 to f32 rounding over 50 steps), while without it the same arm
/// falls; the holding input is then zero (nothing left to hold). In velocity control it is
/// refused.
#[test]
fn gravity_compensation_holds_the_arm_against_gravity() {
    let arm = |compensation: bool, control: ArmControl| {
        UrdfArm::new(
            load(&repo("robots/arm7_description/urdf/arm7.urdf")),
            ArmOptions {
                control,
                gravity_compensation: compensation,
                ..ArmOptions::default()
            },
        )
    };
    let held = arm(true, ArmControl::Torque).unwrap();
    let free = arm(false, ArmControl::Torque).unwrap();
    let start = held
        .state_at(&[("joint2".into(), -0.785), ("joint4".into(), -2.356)])
        .unwrap();
    let mut state = start.clone();
    let mut speed = |plant: &UrdfArm| {
        let mut batch = plant.batch(1, 0.02);
        batch.restore(0, &start);
        for _ in 0..50 {
            batch.apply(0, &[0.0; 7]);
            batch.step();
        }
        batch.read(0, &mut state);
        state.v.iter().fold(0.0f64, |a, v| a.max(v.abs()))
    };
    assert!(speed(&held) < 1e-4, "{:?}", state.v);
    assert!(speed(&free) > 0.5, "{:?}", state.v);
    assert!(pathint::plant::holding_input(&held, &start, 0.02).is_none());
    assert!(pathint::plant::holding_input(&free, &start, 0.02).is_some());
    let err = arm(true, ArmControl::Velocity).err().expect("refused");
    assert!(err.to_string().contains("torque control only"), "{err}");
}

/// A passive joint cannot follow a commanded acceleration: refused with a message.
#[test]
fn acceleration_control_refuses_passive_joints() {
    let err = UrdfArm::new(
        load(&repo("robots/arm7_description/urdf/arm7.urdf")),
        ArmOptions {
            control: ArmControl::Acceleration,
            actuated: Some(vec!["joint1".into(), "joint2".into()]),
            ..ArmOptions::default()
        },
    )
    .err()
    .expect("refused");
    assert!(
        err.to_string().contains("joint3") && err.to_string().contains("passive"),
        "{err}"
    );
}

#[test]
fn velocity_control_integrates_the_commanded_joint_velocity() {
    let arm = UrdfArm::new(
        load(&repo("robots/arm7_description/urdf/arm7.urdf")),
        ArmOptions {
            control: ArmControl::Velocity,
            ..ArmOptions::default()
        },
    )
    .unwrap();
    let dt = 0.02;
    let mut batch = arm.batch(3, dt);
    let start = arm
        .state_at(&[
            ("joint2".into(), -0.785),
            ("joint4".into(), -2.356),
            ("joint6".into(), 1.571),
        ])
        .unwrap();
    for s in 0..3 {
        batch.restore(s, &start);
    }
    let u = [0.5, -0.2, 0.1, 0.3, -0.4, 0.2, 0.6];
    for _ in 0..50 {
        batch.apply(1, &u);
        batch.apply(0, &[0.0; 7]);
        batch.apply(2, &[0.0; 7]);
        batch.step();
    }
    let mut state = PlantState {
        q: vec![],
        v: vec![],
    };
    batch.read(1, &mut state);
    for (i, (q, u)) in state.q.iter().zip(u).enumerate() {
        let want = start.q[i] + u * 50.0 * dt;
        assert!((q - want).abs() < 1e-4, "joint {i}: {q} vs {want}");
    }
    // Gravity does not move velocity-controlled joints; replicas do not disturb each other.
    batch.read(0, &mut state);
    for (i, (q, q0)) in state.q.iter().zip(&start.q).enumerate() {
        assert!((q - q0).abs() < 1e-5, "joint {i}: {q}");
    }
}

#[test]
fn run_finds_package_meshes_through_package_path() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("package_path");
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("layout_a.toml");
    let urdf = repo("tests/data/urdf/layout_a/robot/a.urdf");
    std::fs::write(
        &scenario,
        format!(
            r#"name = "layout_a"
[plant]
type = "urdf"
urdf = "{}"
control = "velocity"
[noise]
nu = 1.0
lambda = 0.1
[task]
duration = 0.1
dt = 0.02
[controller]
samples = 16
"#,
            urdf.display()
        ),
    )
    .unwrap();
    let scenario = scenario.to_str().unwrap();
    let out = pathint(&["run", scenario]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("acme_description") && err.contains("looked in"),
        "{err}"
    );
    let out = pathint(&[
        "run",
        scenario,
        "--package-path",
        "tests/data/urdf/layout_a/pkgs",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Mistakes in a reach cost name the key and what was expected.
#[test]
fn reach_cost_mistakes_are_input_errors() {
    let urdf = repo("robots/planar_3link/planar_3link.urdf");
    let path = repo("scenarios/reach_mistake.toml");
    let scenario = |cost: &str| {
        format!(
            "name = \"r\"\n[plant]\ntype = \"urdf\"\nurdf = \"{}\"\ncontrol = \"velocity\"\n\
             [noise]\nnu = 1.0\nlambda = 0.1\n[task]\nduration = 0.1\ndt = 0.02\n\
             terminal_cost = {{ type = \"reach\", link = \"tool0\", target = [0.5, 0.0, 0.05]{cost} }}\n",
            urdf.display()
        )
    };
    let good = ", orientation = [0.0, 0.0, 0.0, 1.0], orientation_weight = 2.0";
    let s = pathint::scenario::Scenario::parse(&scenario(good), &path).unwrap();
    let arm = s.arm_problem().unwrap();
    let goal = arm
        .costs
        .reach
        .as_ref()
        .unwrap()
        .orientation
        .as_ref()
        .unwrap();
    assert_eq!(goal.target, [0.0, 0.0, 0.0, 1.0]);
    assert_eq!(goal.weight, 2.0);
    for (cost, needle) in [
        (
            ", orientation = [0.0, 0.0, 0.0, 1.0]",
            "needs its `orientation_weight`",
        ),
        (", orientation_weight = 1.0", "needs an `orientation`"),
        (
            ", orientation = [0.0, 0.0, 0.0, 2.0], orientation_weight = 1.0",
            "unit quaternion",
        ),
        (
            ", orientation = [0.0, 0.0, 1.0], orientation_weight = 1.0",
            "needs 4 values",
        ),
        (
            ", orientation = [0.0, 0.0, 0.0, 1.0], orientation_weight = -1.0",
            "must be >= 0",
        ),
    ] {
        let err = pathint::scenario::Scenario::parse(&scenario(cost), &path)
            .err()
            .unwrap_or_else(|| panic!("{cost} was accepted"))
            .to_string();
        assert!(err.contains(needle), "{cost}: {err}");
        assert!(err.contains("task.terminal_cost"), "{cost}: {err}");
    }
    let slit = std::fs::read_to_string(repo("scenarios/double_slit.toml"))
        .unwrap()
        .replace(
            "weight = 1.0 }",
            "weight = 1.0, orientation = [0.0, 0.0, 0.0, 1.0], orientation_weight = 1.0 }",
        );
    let err = pathint::scenario::Scenario::parse(&slit, &path)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("belongs to a `reach` cost"), "{err}");
}

/// `plant.hull_vertices`: a budget cuts the bundled arm7's 32-vertex mesh hulls down (the
/// default, 32, leaves them whole, as does `"all"`); anything else is an input error that
/// names the key.
#[test]
fn the_hull_budget_is_a_scenario_key() {
    let urdf = repo("robots/arm7_description/urdf/arm7.urdf");
    let path = repo("scenarios/hull_budget.toml");
    let scenario = |line: &str| {
        format!(
            "name = \"h\"\n[plant]\ntype = \"urdf\"\nurdf = \"{}\"\ncontrol = \"velocity\"\njoint_limits = \"ignore\"\n{line}\n\
             [noise]\nnu = 1.0\nlambda = 0.1\n[task]\nduration = 0.1\ndt = 0.02\n",
            urdf.display()
        )
    };
    let hulls = |line: &str| {
        let s = pathint::scenario::Scenario::parse(&scenario(line), &path)
            .unwrap_or_else(|e| panic!("{line}: {e}"));
        s.arm_problem().unwrap().plant.simplified_hulls()
    };
    assert!(hulls("").is_empty());
    assert!(hulls("hull_vertices = \"all\"").is_empty());
    let cut = hulls("hull_vertices = 8");
    assert_eq!(cut.len(), 8, "every link of arm7 is a mesh");
    for (link, h) in &cut {
        assert_eq!(h.original_vertices, 32, "{link}");
        assert!(h.vertices <= 8 && h.error > 0.0, "{link}: {h:?}");
    }
    for bad in ["3", "-1", "2.5", "\"some\"", "[8]"] {
        let err =
            pathint::scenario::Scenario::parse(&scenario(&format!("hull_vertices = {bad}")), &path)
                .err()
                .unwrap_or_else(|| panic!("{bad} was accepted"))
                .to_string();
        assert!(
            err.contains("plant.hull_vertices") && err.contains("at least 4"),
            "{bad}: {err}"
        );
    }
    let slit = std::fs::read_to_string(repo("scenarios/double_slit.toml"))
        .unwrap()
        .replace("[noise]", "hull_vertices = 8\n[noise]");
    let err = pathint::scenario::Scenario::parse(&slit, &path)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("plant.hull_vertices") && err.contains("applies only to type = \"urdf\""),
        "{err}"
    );
}

/// Visuals keep their geometry, their pose in the link and the colour of their material
/// (named at the robot level in planar_3link), and mesh visuals load as triangle meshes.
#[test]
fn visuals_keep_geometry_pose_and_material_colour() {
    let model = load(&repo("robots/planar_3link/planar_3link.urdf"));
    let visuals = pathint::urdf::visual::visuals(&model).unwrap();
    assert_eq!(visuals.len(), 4);
    let link1 = &visuals[1];
    assert_eq!(model.links[link1.link], "link1");
    let c = link1.shape.as_cuboid().expect("a box");
    assert!((c.half_extents - parry3d::math::Vector::new(0.2, 0.02, 0.02)).length() < 1e-7);
    assert!((link1.origin.translation.x - 0.2).abs() < 1e-7);
    // rgba 0.93 0.45 0.12 1.
    assert_eq!(link1.color, [237, 115, 31, 255]);
    let arm = load(&repo("robots/arm7_description/urdf/arm7.urdf"));
    let visuals = pathint::urdf::visual::visuals(&arm).unwrap();
    assert_eq!(visuals.len(), 8);
    assert!(visuals.iter().all(|v| v.shape.as_trimesh().is_some()));
}

/// The mimic gripper's finger offsets along the palm's y axis (left, right).
fn fingers_in_palm(arm: &UrdfArm, poses: &[parry3d::math::Pose]) -> (f64, f64) {
    let link = |name: &str| arm.model().link_index(name).unwrap();
    let inv = poses[link("palm")].inverse();
    let y = |l: usize| (inv * poses[l]).translation.y as f64;
    (y(link("left_finger")), y(link("right_finger")))
}

/// Mimic couplings while stepping: in either control mode, with the wrist turning and the
/// leader finger driven, the follower finger's coordinate (read off its pose in the palm)
/// stays equal to the leader's (multiplier 1, offset 0). Rapier solves the coupling as a
/// constraint: 1e-4 m is 1/100 of the travel.
#[test]
fn mimic_followers_track_their_leader_while_stepping() {
    for control in [
        ArmControl::Velocity,
        ArmControl::Acceleration,
        ArmControl::Torque,
    ] {
        let arm = UrdfArm::new(
            load(&repo("tests/data/urdf/mimic.urdf")),
            ArmOptions {
                control,
                gravity: [0.0; 3],
                ..ArmOptions::default()
            },
        )
        .unwrap();
        let fingers = |poses: &[parry3d::math::Pose]| fingers_in_palm(&arm, poses);
        let dt = 0.01;
        let mut batch = arm.batch(1, dt);
        batch.restore(0, &arm.state_at(&[]).unwrap());
        let mut poses = vec![parry3d::math::Pose::IDENTITY; arm.link_count()];
        batch.link_poses(0, &mut poses);
        let (l0, r0) = fingers(&poses);
        // Velocity: 0.5 rad/s and 0.025 m/s; acceleration: 5 rad/s^2 and 0.25 m/s^2; torque:
        // 0.05 N m and 0.02 N on the leader.
        let u = match control {
            ArmControl::Velocity => [0.5, 0.025],
            ArmControl::Acceleration => [5.0, 0.25],
            ArmControl::Torque => [0.05, 0.02],
        };
        let mut state = PlantState {
            q: vec![],
            v: vec![],
        };
        for _ in 0..40 {
            batch.apply(0, &u);
            batch.step();
        }
        batch.read(0, &mut state);
        batch.link_poses(0, &mut poses);
        let (l1, r1) = fingers(&poses);
        let leader = state.q[1];
        match control {
            // 40 steps of 0.01 s at 0.025 m/s, integrated in f32.
            ArmControl::Velocity => assert!((leader - 0.01).abs() < 1e-6, "moved {leader}"),
            // Semi-implicit Euler: a dt^2 n (n + 1) / 2 = 0.25 * 1e-4 * 820.
            ArmControl::Acceleration => {
                assert!((leader - 0.0205).abs() < 1e-6, "moved {leader}")
            }
            ArmControl::Torque => assert!(leader > 0.01, "{control:?}: the leader moved {leader}"),
        }
        assert!(
            ((l1 - l0) - leader).abs() < 1e-4,
            "{control:?}: left {l0} -> {l1}, q {leader}"
        );
        assert!(
            ((r0 - r1) - leader).abs() < 1e-4,
            "{control:?}: right {r0} -> {r1}, q {leader}"
        );
    }
}

/// In velocity control a mimic joint follows its leader's commanded velocity: a passive
/// leader is a clear error, not a Rapier panic.
#[test]
fn velocity_control_needs_mimic_leaders_actuated() {
    let err = UrdfArm::new(
        load(&repo("tests/data/urdf/mimic.urdf")),
        ArmOptions {
            control: ArmControl::Velocity,
            actuated: Some(vec!["wrist_joint".into()]),
            ..ArmOptions::default()
        },
    )
    .err()
    .expect("a passive leader in velocity control is refused")
    .to_string();
    assert!(
        err.contains("finger_joint2") && err.contains("neither actuated nor locked"),
        "{err}"
    );
}

/// A locked joint (a gripper that takes no part in the task) carries no channel and stays
/// where it starts, with its mimic, in either control mode; a velocity in the state does not
/// move it. Restoring writes the coordinate exactly (0 + q), and nothing integrates it after.
#[test]
fn locked_joints_stay_where_they_start() {
    for control in [
        ArmControl::Velocity,
        ArmControl::Acceleration,
        ArmControl::Torque,
    ] {
        let arm = UrdfArm::new(
            load(&repo("tests/data/urdf/mimic.urdf")),
            ArmOptions {
                control,
                locked: vec!["finger_joint1".into()],
                gravity: [0.0; 3],
                ..ArmOptions::default()
            },
        )
        .unwrap();
        assert_eq!(arm.channels(), ["wrist_joint".to_string()]);
        let fingers = |poses: &[parry3d::math::Pose]| fingers_in_palm(&arm, poses);
        let mut batch = arm.batch(1, 0.01);
        let start = PlantState {
            q: vec![0.0, 0.01],
            v: vec![0.0, 0.3],
        };
        batch.restore(0, &start);
        let mut state = start.clone();
        batch.read(0, &mut state);
        let q0 = state.q[1];
        assert!((q0 - 0.01).abs() < 1e-8, "restored at {q0}");
        let mut poses = vec![parry3d::math::Pose::IDENTITY; arm.link_count()];
        batch.link_poses(0, &mut poses);
        let (l0, r0) = fingers(&poses);
        let u = match control {
            ArmControl::Velocity => [0.5],
            ArmControl::Acceleration => [5.0],
            ArmControl::Torque => [0.05],
        };
        for _ in 0..40 {
            batch.apply(0, &u);
            batch.step();
        }
        batch.read(0, &mut state);
        batch.link_poses(0, &mut poses);
        let (l1, r1) = fingers(&poses);
        assert!(
            state.q[0].abs() > 0.05,
            "{control:?}: the wrist moved {}",
            state.q[0]
        );
        assert_eq!(state.q[1], q0, "{control:?}: the locked finger moved");
        assert_eq!(state.v[1], 0.0, "{control:?}");
        assert!(
            (l1 - l0).abs() < 1e-6 && (r1 - r0).abs() < 1e-6,
            "{control:?}: fingers {l0} -> {l1}, {r0} -> {r1}"
        );
    }
    // Locked and actuated at once is a contradiction, named.
    let err = UrdfArm::new(
        load(&repo("tests/data/urdf/mimic.urdf")),
        ArmOptions {
            locked: vec!["finger_joint1".into()],
            actuated: Some(vec!["finger_joint1".into()]),
            ..ArmOptions::default()
        },
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(err.contains("both actuated and locked"), "{err}");
}

/// The holding input of a torque-driven pendulum at angle theta is the gravity torque
/// `m g d sin(theta)`, read from Rapier; applied as a constant it keeps the pendulum where it
/// was. A velocity-driven plant needs none.
#[test]
fn holding_input_is_the_gravity_torque() {
    let path = pendulum(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("holding"));
    let arm = UrdfArm::new(load(&path), ArmOptions::default()).unwrap();
    let theta = 0.7;
    let rest = PlantState {
        q: vec![theta],
        v: vec![0.0],
    };
    let dt = 0.01;
    let hold = pathint::plant::holding_input(&arm, &rest, dt).expect("gravity needs holding");
    let expected = 1.0 * 9.81 * 0.3 * f64::sin(theta);
    assert!(
        (hold[0].abs() - expected).abs() < 1e-3 * expected,
        "{hold:?} against {expected}"
    );
    let mut batch = arm.batch(1, dt);
    batch.restore(0, &rest);
    let mut state = rest.clone();
    for _ in 0..50 {
        batch.apply(0, &hold);
        batch.step();
    }
    batch.read(0, &mut state);
    assert!((state.q[0] - theta).abs() < 1e-3, "{state:?}");
    let velocity = UrdfArm::new(
        load(&path),
        ArmOptions {
            control: ArmControl::Velocity,
            ..ArmOptions::default()
        },
    )
    .unwrap();
    assert_eq!(pathint::plant::holding_input(&velocity, &rest, dt), None);
}

/// Collision shapes sit where the URDF's `<collision><origin>` puts them in their link: the
/// planar arm's first link box is centred 0.25 m along the link, its base plate 0.015 m up.
#[test]
fn collision_probes_keep_their_urdf_origin() {
    let arm = UrdfArm::new(
        load(&repo("robots/planar_2link/planar_2link.urdf")),
        ArmOptions::default(),
    )
    .unwrap();
    let state = arm.state_at(&[("joint1".into(), 0.5)]).unwrap();
    let links = arm.link_poses(&state);
    let probes = arm.probe_poses_at(&state);
    let model = arm.model();
    let offset = |probe: usize| {
        let link = arm.probe_links()[probe];
        let local = links[link].inverse() * probes[probe];
        (model.links[link].clone(), local.translation)
    };
    let found: Vec<(String, [f32; 3])> = (0..probes.len())
        .map(|p| {
            let (name, t) = offset(p);
            (name, t.to_array())
        })
        .collect();
    let near = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    assert!(
        found.iter().any(|(_, t)| near(*t, [0.25, 0.0, 0.0])),
        "{found:?}"
    );
    assert!(
        found.iter().any(|(_, t)| near(*t, [0.0, 0.0, 0.015])),
        "{found:?}"
    );
}

/// A torque-driven arm from `path`, limits ignored, with `locked` joints and `dynamics`.
fn torque_arm(
    path: &Path,
    locked: &[String],
    compensation: bool,
    dynamics: pathint::plant::ArmDynamics,
) -> UrdfArm {
    UrdfArm::new(
        load(path),
        ArmOptions {
            control: ArmControl::Torque,
            locked: locked.to_vec(),
            gravity_compensation: compensation,
            limits: pathint::plant::LimitHandling::Ignore,
            dynamics,
            ..ArmOptions::default()
        },
    )
    .unwrap()
}

/// The joint-space step against Rapier's multibody pipeline, an independent computation
/// of the same dynamics (a dense mass matrix from body jacobians, factored): one step of `dt =
/// 1e-3` from random states, velocities and torques, on arm7, the Panda (fingers locked, with
/// and without gravity compensation) and a damped planar 3-link arm.
///
/// The two integrate differently in one respect: Rapier makes the Coriolis forces
/// semi-implicit (`dt dC/dv` in its mass matrix). Their accelerations then differ by about
/// `dt |dC/dv| / |M|`, `dt |v|` times a factor of order one: 1e-3 rad/s x 1 rad/s here. The
/// bound 1% of the largest acceleration leaves that a margin of about 10, and f32 rounding
/// of the velocity change (`1e-7 |v| / (a dt)`, 1e-4 relative) far below it; a wrong
/// inertia, axis or sign, or a missing Coriolis term, is of order one.
#[test]
fn joint_space_dynamics_match_rapiers_multibody() {
    use pathint::plant::ArmDynamics;
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("articulated");
    std::fs::create_dir_all(&dir).unwrap();
    let damped = dir.join("planar_3link_damped.urdf");
    std::fs::write(
        &damped,
        std::fs::read_to_string(repo("robots/planar_3link/planar_3link.urdf"))
            .unwrap()
            .replace("damping=\"0.0\"", "damping=\"0.7\""),
    )
    .unwrap();
    let panda = repo("robots/example-robot-data/robots/panda_description/urdf/panda.urdf");
    let robots: [(&Path, Vec<String>, bool); 6] = [
        (
            &repo("robots/arm7_description/urdf/arm7.urdf"),
            vec![],
            false,
        ),
        (&panda, vec!["panda_finger_joint1".into()], false),
        (&panda, vec![], false),
        (&panda, vec!["panda_finger_joint1".into()], true),
        (&damped, vec![], false),
        (
            &repo("robots/planar_2link/planar_2link.urdf"),
            vec![],
            false,
        ),
    ];
    let dt = 1e-3;
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for (path, locked, compensation) in robots {
        let arm = |dynamics| torque_arm(path, &locked, compensation, dynamics);
        let (ours, rapier) = (arm(ArmDynamics::JointSpace), arm(ArmDynamics::Rapier));
        let n = ours.dof_names().len();
        let m = ours.channels().len();
        for trial in 0..5 {
            let mut start = ours.state_at(&[]).unwrap();
            for (i, name) in ours.dof_names().iter().enumerate() {
                if locked.contains(name) {
                    continue;
                }
                start.q[i] += rng.random_range(-1.0..1.0);
                start.v[i] = rng.random_range(-1.0..1.0);
            }
            let tau: Vec<f64> = (0..m).map(|_| rng.random_range(-2.0..2.0)).collect();
            let acceleration = |plant: &UrdfArm| -> Vec<f64> {
                let mut batch = plant.batch(1, dt);
                batch.restore(0, &start);
                batch.apply(0, &tau);
                batch.step();
                let mut after = start.clone();
                batch.read(0, &mut after);
                (0..n).map(|i| (after.v[i] - start.v[i]) / dt).collect()
            };
            let (a, b) = (acceleration(&ours), acceleration(&rapier));
            let scale = b.iter().fold(0.0f64, |s, x| s.max(x.abs()));
            assert!(scale > 0.1, "{}: nothing moves: {b:?}", path.display());
            for i in 0..n {
                assert!(
                    (a[i] - b[i]).abs() <= 0.01 * scale,
                    "{} (trial {trial}, compensation {compensation}): joint {} \
                     accelerates {} here, {} in Rapier\nours  {a:?}\nrapier {b:?}",
                    path.display(),
                    ours.dof_names()[i],
                    a[i],
                    b[i],
                );
            }
        }
    }
}

/// A spatial chain with a moving prismatic joint: a shoulder about z, an elbow about y
/// (gravity acts on it), a slider along the forearm and a wrist about x, every link's centre
/// of mass off its joint's axis and its inertia not diagonal in the joint's frame.
const SLIDER_CHAIN: &str = r#"<?xml version="1.0"?>
<robot name="slider_chain">
  <link name="base"><inertial><mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="upper"><inertial><origin xyz="0.05 0.02 0.15" rpy="0.1 0 0.2"/><mass value="1.5"/><inertia ixx="0.012" ixy="0.001" ixz="0" iyy="0.011" iyz="0.0005" izz="0.004"/></inertial></link>
  <link name="fore"><inertial><origin xyz="0.12 0 0.01" rpy="0 0.3 0"/><mass value="0.9"/><inertia ixx="0.002" ixy="0" ixz="0.0003" iyy="0.006" iyz="0" izz="0.0055"/></inertial></link>
  <link name="slide"><inertial><origin xyz="0.04 0.01 0" rpy="0 0 0"/><mass value="0.6"/><inertia ixx="0.0008" ixy="0.0001" ixz="0" iyy="0.0012" iyz="0" izz="0.001"/></inertial></link>
  <link name="hand"><inertial><origin xyz="0.03 0.02 0.01" rpy="0.2 0.1 0"/><mass value="0.4"/><inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0005" iyz="0.00005" izz="0.0003"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="20"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0.02 0 0.3"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="20"/></joint>
  <joint name="slider" type="prismatic"><parent link="fore"/><child link="slide"/><origin xyz="0.2 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="50" velocity="5"/></joint>
  <joint name="wrist" type="revolute"><parent link="slide"/><child link="hand"/><origin xyz="0.08 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="50" velocity="20"/></joint>
</robot>
"#;

/// The joint-space step against Rapier's multibody pipeline along 200-step trajectories of
/// the slider chain (a moving prismatic joint), Rapier's own, under random torques, from
/// joint speeds up to 10 rad/s (1 m/s on the slider), under gravity: at every state of each
/// trajectory the two steps' accelerations `a` and `a_R` are compared as a force, the
/// residual `M (a - a_R)` per joint with `M` Rapier's own (read from its responses to unit
/// torques), against the largest generalised force `f` at stake there (the torques, and the
/// bias forces `tau - M a_R`: Coriolis and gravity).
///
/// The bound: the two integrators differ in how the velocity-dependent forces enter the
/// step (Rapier semi-implicit in the Coriolis terms, ours linearised implicit), by about
/// `dt |dC/dv| |dv|` in force, `dt |v|` times the forces at stake (`C` is quadratic in
/// `v`): 1e-3 x 10 = 1% at 10 rad/s (gravity and the torques take the light wrist faster
/// along the way). The bound is three times that at each state's fastest joint, plus 0.1%
/// for f32 rounding; a wrong inertia, axis, sign or lever is of order one.
#[test]
fn joint_space_dynamics_match_rapier_along_fast_trajectories_with_a_slider() {
    use pathint::plant::ArmDynamics;
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("articulated");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("slider_chain.urdf");
    std::fs::write(&path, SLIDER_CHAIN).unwrap();
    let arm = |dynamics| torque_arm(&path, &[], false, dynamics);
    let (ours, rapier) = (arm(ArmDynamics::JointSpace), arm(ArmDynamics::Rapier));
    let n = ours.dof_names().len();
    assert_eq!((n, ours.channels().len()), (4, 4));
    let slider = ours.dof_names().iter().position(|d| d == "slider").unwrap();
    let dt = 1e-3;
    let step = |plant: &UrdfArm, x: &PlantState, tau: &[f64]| -> PlantState {
        let mut batch = plant.batch(1, dt);
        batch.restore(0, x);
        batch.apply(0, tau);
        batch.step();
        let mut after = x.clone();
        batch.read(0, &mut after);
        after
    };
    let accel = |plant: &UrdfArm, x: &PlantState, tau: &[f64]| -> nalgebra::DVector<f64> {
        let after = step(plant, x, tau);
        nalgebra::DVector::from_iterator(n, (0..n).map(|i| (after.v[i] - x.v[i]) / dt))
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(27);
    // Torques of the order each joint's inertia asks for (N m, N on the slider): about
    // 100 rad/s^2 at most, so that the states stay near the speeds they start at.
    let torque_scale = [3.0, 3.0, 1.0, 0.05];
    let (mut worst, mut fastest, mut slid) = (0.0f64, 0.0f64, 0.0f64);
    for trajectory in 0..4 {
        let mut x = ours.state_at(&[]).unwrap();
        for i in 0..n {
            let (q, v) = if i == slider {
                (0.05, 1.0)
            } else {
                (1.0, 10.0)
            };
            x.q[i] += rng.random_range(-q..q);
            x.v[i] = rng.random_range(-v..v);
        }
        for k in 0..200 {
            let tau: Vec<f64> = torque_scale
                .iter()
                .map(|s| s * rng.random_range(-1.0..1.0))
                .collect();
            let (a, a_r) = (accel(&ours, &x, &tau), accel(&rapier, &x, &tau));
            // Rapier's mass matrix (with its implicit terms) from its responses to unit
            // torques: column j of its inverse is the change of a_R per unit of tau_j.
            let mut inverse = nalgebra::DMatrix::zeros(n, n);
            for j in 0..n {
                let mut pushed = tau.clone();
                pushed[j] += 1.0;
                inverse.set_column(j, &(accel(&rapier, &x, &pushed) - &a_r));
            }
            let mass = inverse.try_inverse().expect("an invertible mass matrix");
            let bias = nalgebra::DVector::from_column_slice(&tau) - &mass * &a_r;
            let at_stake = tau
                .iter()
                .chain(bias.iter())
                .fold(0.0f64, |m, f| m.max(f.abs()));
            let residual = &mass * (&a - &a_r);
            let relative = residual.amax() / at_stake;
            let speed = x.v.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let bound = 3.0 * dt * speed + 1e-3;
            worst = worst.max(relative / bound);
            fastest = fastest.max(speed);
            slid = slid.max(x.v[slider].abs());
            assert!(
                relative <= bound,
                "trajectory {trajectory}, step {k}: residual {residual} against {at_stake} \
                 (bound {bound})\nstate {x:?}\nours {a}\nrapier {a_r}"
            );
            x = step(&rapier, &x, &tau);
        }
    }
    assert!(fastest > 8.0 && slid > 0.5, "{fastest} rad/s, {slid} m/s");
    eprintln!("worst residual {worst:.2} of its bound; up to {fastest:.1} rad/s");
}

/// Self-collision is swept, as obstacle kills are: the planar 3-link arm folded back over
/// its first link (joint2 = 2.5) swings its last link across the first within one step
/// (joint3 from 1.31 to 3.11 rad). At both ends the two links are apart; half-way, link3
/// points straight down across link1. The step is forbidden, naming the two, while each end
/// alone is not, nor a step that stops short of the crossing (1.31 to 1.5 rad), in which
/// link3 passes over the base plate whose top face its underside rests on (touching, not
/// overlapping).
#[test]
fn self_collision_is_swept_across_a_step() {
    let arm = UrdfArm::new(
        load(&repo("robots/planar_3link/planar_3link.urdf")),
        ArmOptions {
            control: ArmControl::Velocity,
            limits: pathint::plant::LimitHandling::Ignore,
            ..ArmOptions::default()
        },
    )
    .unwrap();
    let poses = |q3: f64| {
        let state = arm
            .state_at(&[("joint2".into(), 2.5), ("joint3".into(), q3)])
            .unwrap();
        (state.clone(), arm.probe_poses_at(&state))
    };
    fn step<'a>(
        before: &'a (PlantState, Vec<parry3d::math::Pose>),
        after: &'a (PlantState, Vec<parry3d::math::Pose>),
    ) -> Transition<'a> {
        Transition {
            before: &before.0,
            from: &before.1,
            after: &after.0,
            to: &after.1,
        }
    }
    let (from, to, short) = (poses(1.31), poses(3.11), poses(1.5));
    for still in [&from, &to, &short] {
        assert!(!arm.forbidden(&Transition::still(&still.0, &still.1)));
    }
    assert!(!arm.forbidden(&step(&from, &short)));
    assert!(arm.forbidden(&step(&from, &to)));
    let why = arm.forbidden_reason(&step(&from, &to)).expect("a contact");
    assert!(why.contains("`link1`") && why.contains("`link3`"), "{why}");
}
