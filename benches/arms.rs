//! Arm rollout throughput: pathint's rollout engine against MuJoCo on the same URDFs, in one
//! run on one machine.
//!
//! Run with `cargo bench --bench arms` (`-- --quick` for fewer repeats, `-- --no-mujoco` for
//! pathint alone). The workload on both sides: N = 1000 rollouts of 50 steps of 0.02 s from the
//! Panda's ready pose, torque control under gravity with gravity compensation (pathint: the
//! rollouts drift along `plant::holding_input`; MuJoCo: `gravcomp = 1` on every body) plus
//! i.i.d. Gaussian torques of 1 N m per step and joint (pathint: `nu = 0.02` at dt = 0.02),
//! one ball obstacle of radius 0.05 m at (0.5, 0, 0.3), joint limits not part of the task.
//! Robots: the Panda of example-robot-data (fingers locked; its SRDF's pairs not checked) and
//! the bundled arm7 (MuJoCo: capsules inscribed in its links' STL cylinders, `arm7`, and the
//! STL hulls themselves, `arm7-mesh`). pathint's self-collision on or off (on: contact between
//! links kills the rollout), MuJoCo's contacts on or off. Throughput is rollout-steps per
//! second, `N x 50 / wall time`, the median of the repeats; for pathint a rollout that dies
//! stops, so the table also gives the fraction of the steps it simulated.
//!
//! MuJoCo runs from `benches/mujoco_arms.py` in a virtualenv under `target/mujoco-venv`
//! (created with pip on first use; `PATHINT_MUJOCO_PYTHON` names another interpreter).

mod common;
use common::time_sample;
use pathint::plant::holding_input;
use pathint::sampler::Proposal;
use pathint::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::Command;

const N: usize = 1000;
const STEPS: usize = 50;
const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A torque-driven scenario of `urdf` from the ready pose (`joint` names its joints
/// `{joint}1..7`), written where benchmarks keep their files.
fn scenario(name: &str, urdf: &Path, joint: &str, extra: &str, self_collision: bool) -> Scenario {
    let start: Vec<String> = READY
        .iter()
        .enumerate()
        .map(|(i, q)| format!("{joint}{} = {q}", i + 1))
        .collect();
    let text = format!(
        r#"name = "{name}"
[plant]
type = "urdf"
urdf = "{urdf}"
control = "torque"
start = {{ {start} }}
self_collision = "{collision}"
joint_limits = "ignore"
{extra}
[noise]
nu = 0.02
lambda = 1.0
[task]
duration = {duration}
dt = 0.02
[[obstacle]]
shape = "ball"
radius = 0.05
center = [0.5, 0.0, 0.3]
"#,
        urdf = urdf.display(),
        start = start.join(", "),
        collision = if self_collision { "kill" } else { "ignore" },
        duration = STEPS as f64 * 0.02,
    );
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, &text).expect("the bench writes its scenario");
    Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Median seconds of one `sample` call of N rollouts, and the fraction of the N x STEPS
/// steps simulated (dead rollouts stop).
fn time_pathint(scenario: &Scenario, threads: usize, repeats: usize) -> (f64, f64) {
    let problem = scenario.arm_problem().expect("an arm");
    let start = scenario.start_state(None);
    let hold = holding_input(&problem.plant, &start, problem.dt).expect("gravity to hold");
    let plan: Vec<f64> = (0..STEPS).flat_map(|_| hold.iter().copied()).collect();
    let proposal = Proposal::nominal(plan);
    let t = time_sample(&problem, &start, &proposal, N, STEPS, threads, 1, repeats);
    (t.secs, t.simulated / (N * STEPS) as f64)
}

/// The MuJoCo side's numbers: `robot -> threads -> contacts -> rollout-steps/s`.
fn mujoco(repeats: usize) -> Result<serde_json::Value, String> {
    let python = match std::env::var_os("PATHINT_MUJOCO_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => {
            let venv = root().join("target/mujoco-venv");
            let python = venv.join("bin/python");
            if !python.exists() {
                eprintln!("installing mujoco into {}", venv.display());
                let ok = Command::new("python3")
                    .args(["-m", "venv"])
                    .arg(&venv)
                    .status()
                    .is_ok_and(|s| s.success())
                    && Command::new(&python)
                        .args(["-m", "pip", "install", "--quiet", "mujoco==4.1.0", "numpy"])
                        .status()
                        .is_ok_and(|s| s.success());
                if !ok {
                    return Err("could not install mujoco with pip".into());
                }
            }
            python
        }
    };
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mujoco_arms.json");
    let status = Command::new(&python)
        .arg(root().join("benches/mujoco_arms.py"))
        .args(["--rollouts", &N.to_string(), "--steps", &STEPS.to_string()])
        .args(["--repeats", &repeats.to_string(), "--json"])
        .arg(&out)
        .status()
        .map_err(|e| format!("{}: {e}", python.display()))?;
    if !status.success() {
        return Err(format!("benches/mujoco_arms.py failed ({status})"));
    }
    let text = std::fs::read_to_string(&out).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| e.to_string())
}

/// MuJoCo's median rollout-steps/s for a robot, thread count and contact setting.
fn mujoco_rate(
    json: &serde_json::Value,
    robot: &str,
    threads: usize,
    contacts: bool,
) -> Option<f64> {
    let setting = if contacts { "on" } else { "off" };
    json["median_rollout_steps_per_s"][robot][threads.to_string()][setting].as_f64()
}

/// Speed-up of 2 threads over 1 at N = 200, against what this machine's two cores give two
/// independent single-thread samplers side by side (the ceiling no code can pass: shared
/// caches, memory bandwidth and clocks).
fn parallel_efficiency(robots: &[(&str, PathBuf, &str, &str)], repeats: usize) {
    const SAMPLES: usize = 200;
    let repeats = 3 * repeats;
    println!();
    println!(
        "Parallel efficiency, N = {SAMPLES} rollouts x {STEPS} steps, median of {repeats} calls:"
    );
    println!();
    println!(
        "| robot | 1 thread ms | 2 threads ms | speed-up | two 1-thread samplers side by side ms | ceiling |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    let arm_reach = Scenario::load(root().join("scenarios/arm_reach.toml")).expect("arm_reach");
    let mut cases: Vec<(String, Scenario)> = robots
        .iter()
        .map(|(name, urdf, joint, extra)| {
            let s = scenario(&format!("parallel_{name}"), urdf, joint, extra, true);
            (format!("{name} (torque)"), s)
        })
        .collect();
    cases.push(("arm_reach (arm7, velocity)".into(), arm_reach));
    for (name, s) in &cases {
        let problem = s.arm_problem().expect("an arm");
        let start = s.start_state(None);
        let proposal = match holding_input(&problem.plant, &start, problem.dt) {
            Some(hold) => Proposal::nominal((0..STEPS).flat_map(|_| hold.clone()).collect()),
            None => Proposal::naive(),
        };
        let time = |threads| {
            time_sample(
                &problem, &start, &proposal, SAMPLES, STEPS, threads, 2, repeats,
            )
            .secs
        };
        let one = time(1);
        let two = time(2);
        let side_by_side = std::thread::scope(|scope| {
            let a = scope.spawn(|| time(1));
            let b = scope.spawn(|| time(1));
            0.5 * (a.join().expect("a sampler") + b.join().expect("a sampler"))
        });
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            1e3 * one,
            1e3 * two,
            one / two,
            1e3 * side_by_side,
            2.0 * one / side_by_side
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let with_mujoco = !args.iter().any(|a| a == "--no-mujoco");
    let repeats = if quick { 5 } else { 7 };
    let fetch = Command::new("python3")
        .arg(root().join("robots/tools/fetch_example_robot_data.py"))
        .status();
    assert!(
        fetch.is_ok_and(|s| s.success()),
        "fetching example-robot-data failed"
    );
    let panda = root().join("robots/example-robot-data/robots/panda_description/urdf/panda.urdf");
    let arm7 = root().join("robots/arm7_description/urdf/arm7.urdf");
    let panda_extra = "locked = [\"panda_finger_joint1\"]";
    let robots: [(&str, PathBuf, &str, &str); 2] = [
        ("panda", panda, "panda_joint", panda_extra),
        (
            "arm7",
            arm7,
            "joint",
            "self_collision_ignore = [[\"link5\", \"link7\"]]",
        ),
    ];

    let reference = if with_mujoco {
        match mujoco(repeats) {
            Ok(json) => Some(json),
            Err(why) => {
                eprintln!("MuJoCo reference not run: {why}");
                None
            }
        }
    } else {
        None
    };
    println!(
        "| robot | threads | self-collision / contacts | pathint dynamics | pathint rollout-steps/s | steps simulated | MuJoCo rollout-steps/s | ratio |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for (name, urdf, joint, extra) in &robots {
        for collision in [true, false] {
            for (threads, dynamics) in [1, 2]
                .into_iter()
                .flat_map(|t| ["joint_space", "rapier"].map(|d| (t, d)))
            {
                let s = scenario(
                    &format!("bench_{name}_{collision}_{dynamics}"),
                    urdf,
                    joint,
                    &format!("{extra}\ndynamics = \"{dynamics}\""),
                    collision,
                );
                let (secs, simulated) = time_pathint(&s, threads, repeats);
                let rate = (N * STEPS) as f64 / secs;
                let theirs = reference
                    .as_ref()
                    .and_then(|j| mujoco_rate(j, name, threads, collision));
                let (theirs_text, ratio) = match theirs {
                    Some(t) => (format!("{t:.0}"), format!("{:.2}", rate / t)),
                    None => ("-".into(), "-".into()),
                };
                println!(
                    "| {name} | {threads} | {} | {dynamics} | {rate:.0} | {:.0}% | {theirs_text} | {ratio} |",
                    if collision { "on" } else { "off" },
                    100.0 * simulated
                );
            }
        }
    }
    parallel_efficiency(&robots, repeats);
    if let Some(json) = &reference {
        for (threads, contacts) in [(1, true), (2, true), (1, false), (2, false)] {
            if let Some(r) = mujoco_rate(json, "arm7-mesh", threads, contacts) {
                println!(
                    "MuJoCo arm7-mesh (the STL hulls), {threads} thread(s), contacts {}: {r:.0} rollout-steps/s",
                    if contacts { "on" } else { "off" }
                );
            }
        }
    }
}
