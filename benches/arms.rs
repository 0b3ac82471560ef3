//! Arm rollout throughput: pathint's rollout engine against MuJoCo on the same URDFs, in one
//! run on one machine.
//!
//! Run with `cargo bench --bench arms` (`-- --quick` for fewer repeats, `-- --no-mujoco` for
//! pathint alone, `-- --parallel` for the parallel-efficiency table alone, `-- --fingers` for
//! the Panda with free fingers against locked alone, `-- --push` for contact rollouts on
//! cylinder_push's scene alone, see `push`). The workload on both sides: N = 1000 rollouts of 50 steps of 0.02 s from the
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
//! The host is shared: its load moves between minutes. So each repeat is a round of one
//! pathint call and one MuJoCo call of the same configuration, one after the other, and the
//! ratio is the median of the rounds' ratios (the same for the parallel efficiency: each
//! round times 1 thread, 2 threads and two 1-thread samplers side by side).
//!
//! MuJoCo runs from `benches/mujoco_arms.py --serve` in a virtualenv under `target/mujoco-venv`
//! (created with pip on first use; `PATHINT_MUJOCO_PYTHON` names another interpreter).

// Shared with benches/rollouts.rs, which times whole configurations (`time_sample`).
#[allow(dead_code)]
mod common;
use common::{SampleTimer, median};
use pathint::plant::holding_input;
use pathint::sampler::Proposal;
use pathint::scenario::Scenario;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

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

/// The pathint side of one configuration: the arm problem of a scenario and its start,
/// driven along the holding torque (or the naive proposal when there is none to hold).
struct ArmJob {
    problem: pathint::problem::Problem<pathint::plant::UrdfArm>,
    start: pathint::plant::PlantState,
    proposal: Proposal,
}

impl ArmJob {
    fn new(scenario: &Scenario) -> Self {
        let problem = scenario.arm_problem().expect("an arm");
        let start = scenario.start_state(None);
        let proposal = match holding_input(&problem.plant, &start, problem.dt) {
            Some(hold) => Proposal::nominal((0..STEPS).flat_map(|_| hold.clone()).collect()),
            None => Proposal::naive(),
        };
        Self {
            problem,
            start,
            proposal,
        }
    }

    fn timer(&self, samples: usize, threads: usize) -> SampleTimer<'_, pathint::plant::UrdfArm> {
        SampleTimer::new(
            &self.problem,
            &self.start,
            &self.proposal,
            samples,
            STEPS,
            threads,
        )
    }
}

/// `benches/mujoco_arms.py --serve`: MuJoCo's models built once, timed one call per request,
/// so that its calls alternate with pathint's and both see the same host load.
struct Mujoco {
    child: Child,
    requests: ChildStdin,
    answers: BufReader<ChildStdout>,
}

impl Mujoco {
    /// The arms' server, `benches/mujoco_arms.py`.
    fn start() -> Result<Self, String> {
        Self::serve(
            "benches/mujoco_arms.py",
            &["--rollouts", &N.to_string(), "--steps", &STEPS.to_string()],
        )
    }

    /// A server script started with `args` and `--serve`, once it says it is ready.
    fn serve(script: &str, args: &[&str]) -> Result<Self, String> {
        let python = mujoco_python()?;
        let mut child = Command::new(&python)
            .arg(root().join(script))
            .args(args)
            .arg("--serve")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| format!("{}: {e}", python.display()))?;
        let requests = child.stdin.take().expect("a piped stdin");
        let mut answers = BufReader::new(child.stdout.take().expect("a piped stdout"));
        let mut line = String::new();
        answers
            .read_line(&mut line)
            .map_err(|e| format!("{script}: {e}"))?;
        if line.trim() != "ready" {
            return Err(format!("{script} --serve did not start"));
        }
        Ok(Self {
            child,
            requests,
            answers,
        })
    }

    /// MuJoCo's rollout-steps/s in one call of a robot, thread count and contact setting.
    fn rate(&mut self, robot: &str, threads: usize, contacts: bool) -> f64 {
        let setting = if contacts { "on" } else { "off" };
        (N * STEPS) as f64 / self.seconds(&format!("{robot} {threads} {setting}"))
    }

    /// The seconds of the one call a request asks for.
    fn seconds(&mut self, request: &str) -> f64 {
        writeln!(self.requests, "{request}").expect("a request to MuJoCo");
        let mut line = String::new();
        self.answers
            .read_line(&mut line)
            .expect("an answer from MuJoCo");
        line.trim()
            .parse()
            .unwrap_or_else(|_| panic!("MuJoCo answered {line:?} to {request:?}"))
    }
}

impl Drop for Mujoco {
    fn drop(&mut self) {
        // The server keeps nothing worth a clean exit.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The interpreter with MuJoCo: `PATHINT_MUJOCO_PYTHON`, or a virtualenv under `target/`
/// created with pip on first use.
fn mujoco_python() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("PATHINT_MUJOCO_PYTHON") {
        return Ok(PathBuf::from(p));
    }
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
    Ok(python)
}

/// Speed-up of 2 threads over 1 at N = 200, against what this machine's two cores give two
/// independent single-thread samplers side by side (the ceiling no code can pass: shared
/// caches, memory bandwidth and clocks). Each round times the three, one after the other, so
/// a change of the host's load between rounds moves all three; the speed-up and the ceiling
/// are the medians of the rounds' ratios.
/// The Panda with its fingers free (a mimic joint: `panda_finger_joint2` follows
/// `panda_finger_joint1`, solved in the leader's coordinate by the joint-space dynamics)
/// against the same Panda with them locked: rollout-steps/s of each, rounds alternating, the
/// ratio the median of the rounds' ratios; self-collision off (the free fingers touch at the
/// ready pose).
fn free_fingers(panda: &Path, repeats: usize) {
    println!();
    println!(
        "The Panda's fingers free against locked, N = {N} rollouts x {STEPS} steps, {repeats} rounds (medians):"
    );
    println!();
    println!(
        "| threads | locked rollout-steps/s | free rollout-steps/s | steps simulated (free) | ratio |"
    );
    println!("| --- | --- | --- | --- | --- |");
    let locked = scenario(
        "fingers_locked",
        panda,
        "panda_joint",
        "locked = [\"panda_finger_joint1\"]",
        false,
    );
    let free = scenario("fingers_free", panda, "panda_joint", "", false);
    let (locked, free) = (ArmJob::new(&locked), ArmJob::new(&free));
    for threads in [1, 2] {
        let (a, b) = (locked.timer(N, threads), free.timer(N, threads));
        a.warm_up(1);
        b.warm_up(1);
        let mut rounds = Vec::new();
        for r in 0..repeats as u64 {
            let (la, _) = a.call(r + 1);
            let (lb, simulated) = b.call(r + 1);
            rounds.push(((N * STEPS) as f64 / la, (N * STEPS) as f64 / lb, simulated));
        }
        let simulated =
            rounds.iter().map(|r| r.2).sum::<usize>() as f64 / (repeats * N * STEPS) as f64;
        println!(
            "| {threads} | {:.0} | {:.0} | {:.0}% | {:.2} |",
            median(rounds.iter().map(|r| r.0)),
            median(rounds.iter().map(|r| r.1)),
            100.0 * simulated,
            median(rounds.iter().map(|r| r.1 / r.0)),
        );
    }
}

fn parallel_efficiency(robots: &[(&str, PathBuf, &str, &str)], repeats: usize) {
    const SAMPLES: usize = 200;
    let rounds = 3 * repeats;
    println!();
    println!(
        "Parallel efficiency, N = {SAMPLES} rollouts x {STEPS} steps, {rounds} rounds (medians):"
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
        let job = ArmJob::new(s);
        let (one, two) = (job.timer(SAMPLES, 1), job.timer(SAMPLES, 2));
        let (left, right) = (job.timer(SAMPLES, 1), job.timer(SAMPLES, 1));
        for t in [&one, &two, &left, &right] {
            t.warm_up(2);
        }
        let mut times = Vec::new();
        for r in 0..rounds as u64 {
            let seed = r + 1;
            let a = one.call(seed).0;
            let b = two.call(seed).0;
            let side_by_side = std::thread::scope(|scope| {
                let l = scope.spawn(|| left.call(seed).0);
                let r = scope.spawn(|| right.call(seed + 1000).0);
                0.5 * (l.join().expect("a sampler") + r.join().expect("a sampler"))
            });
            times.push((a, b, side_by_side));
        }
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            1e3 * median(times.iter().map(|t| t.0)),
            1e3 * median(times.iter().map(|t| t.1)),
            median(times.iter().map(|t| t.0 / t.1)),
            1e3 * median(times.iter().map(|t| t.2)),
            median(times.iter().map(|t| 2.0 * t.0 / t.2)),
        );
    }
}

/// Contact rollouts against MuJoCo on cylinder_push's scene (`benches/mujoco_push.py`
/// describes MuJoCo's side): every rollout starts at rest with the pusher touching the cart
/// from the left and pushes it, a drift of (2, 0) N plus the scenario's force noise (nu =
/// 0.3 N^2 s), 50 steps of 0.02 s; the scenario's own costs are evaluated along pathint's
/// rollouts. At the control step's 32 rollouts and at 1000, on 1 and 2 threads, rounds
/// alternating one pathint call and one MuJoCo call; the ratio is the median of the rounds'
/// ratios.
fn push(repeats: usize) {
    let scenario = Scenario::load(root().join("scenarios/cylinder_push.toml")).expect("bundled");
    let problem = scenario.point_mass_problem().expect("a point mass");
    let start = problem.plant.state_with([-0.5, 0.0, 0.0], &[[0.0; 3]]);
    let proposal = Proposal::nominal((0..STEPS).flat_map(|_| [2.0, 0.0]).collect());
    let mut reference = Mujoco::serve("benches/mujoco_push.py", &["--steps", &STEPS.to_string()])
        .map_err(|why| eprintln!("MuJoCo reference not run: {why}"))
        .ok();
    println!(
        "Contact rollouts on cylinder_push's scene, {STEPS} steps from a push, {repeats} rounds of one pathint call then one MuJoCo call (medians):"
    );
    println!();
    println!(
        "| rollouts | threads | pathint rollout-steps/s | steps simulated | MuJoCo rollout-steps/s | ratio |"
    );
    println!("| --- | --- | --- | --- | --- | --- |");
    for samples in [32, 1000] {
        for threads in [1, 2] {
            let timer = SampleTimer::new(&problem, &start, &proposal, samples, STEPS, threads);
            timer.warm_up(1);
            let mut rounds = Vec::new();
            for r in 0..repeats as u64 {
                let (secs, simulated) = timer.call(r + 1);
                let theirs = reference
                    .as_mut()
                    .map(|m| (samples * STEPS) as f64 / m.seconds(&format!("{samples} {threads}")));
                rounds.push(((samples * STEPS) as f64 / secs, simulated, theirs));
            }
            let rate = median(rounds.iter().map(|r| r.0));
            let simulated = rounds.iter().map(|r| r.1).sum::<usize>() as f64
                / (repeats * samples * STEPS) as f64;
            let (theirs, ratio) = if reference.is_some() {
                (
                    format!("{:.0}", median(rounds.iter().filter_map(|r| r.2))),
                    format!(
                        "{:.2}",
                        median(rounds.iter().filter_map(|r| Some(r.0 / r.2?)))
                    ),
                )
            } else {
                ("-".into(), "-".into())
            };
            println!(
                "| {samples} | {threads} | {rate:.0} | {:.0}% | {theirs} | {ratio} |",
                100.0 * simulated
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let with_mujoco = !args.iter().any(|a| a == "--no-mujoco");
    let parallel_only = args.iter().any(|a| a == "--parallel");
    let repeats = if quick { 5 } else { 7 };
    if args.iter().any(|a| a == "--push") {
        push(repeats);
        return;
    }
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
    if parallel_only {
        parallel_efficiency(&robots, repeats);
        return;
    }
    if args.iter().any(|a| a == "--fingers") {
        free_fingers(&robots[0].1, repeats);
        return;
    }

    let mut reference = if with_mujoco {
        Mujoco::start()
            .map_err(|why| eprintln!("MuJoCo reference not run: {why}"))
            .ok()
    } else {
        None
    };
    println!(
        "Rollout throughput, N = {N} rollouts x {STEPS} steps, {repeats} rounds, each one pathint call then one MuJoCo call (medians; the ratio is the median of the rounds' ratios):"
    );
    println!();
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
                let job = ArmJob::new(&s);
                let timer = job.timer(N, threads);
                timer.warm_up(1);
                let mut rounds = Vec::new();
                for r in 0..repeats as u64 {
                    let (secs, simulated) = timer.call(r + 1);
                    let theirs = reference.as_mut().map(|m| m.rate(name, threads, collision));
                    rounds.push(((N * STEPS) as f64 / secs, simulated, theirs));
                }
                let rate = median(rounds.iter().map(|r| r.0));
                let simulated =
                    rounds.iter().map(|r| r.1).sum::<usize>() as f64 / (repeats * N * STEPS) as f64;
                let (theirs_text, ratio) = if reference.is_some() {
                    let theirs = median(rounds.iter().filter_map(|r| r.2));
                    let ratio = median(rounds.iter().filter_map(|r| Some(r.0 / r.2?)));
                    (format!("{theirs:.0}"), format!("{ratio:.2}"))
                } else {
                    ("-".into(), "-".into())
                };
                println!(
                    "| {name} | {threads} | {} | {dynamics} | {rate:.0} | {:.0}% | {theirs_text} | {ratio} |",
                    if collision { "on" } else { "off" },
                    100.0 * simulated
                );
            }
        }
    }
    if let Some(m) = reference.as_mut() {
        println!();
        for (threads, contacts) in [(1, true), (2, true), (1, false), (2, false)] {
            let r = median((0..repeats).map(|_| m.rate("arm7-mesh", threads, contacts)));
            println!(
                "MuJoCo arm7-mesh (the STL hulls), {threads} thread(s), contacts {}: {r:.0} rollout-steps/s",
                if contacts { "on" } else { "off" }
            );
        }
    }
    drop(reference);
    free_fingers(&robots[0].1, repeats);
    parallel_efficiency(&robots, repeats);
}
