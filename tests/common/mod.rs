//! Closed forms from Kappen (2005) and scenario builders shared by the tests.
#![allow(dead_code)]

use pathint::controller::Controller;
use pathint::plant::{PlantState, PointMass};
use pathint::scenario::Scenario;
use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

/// The key of the rollout streams of episode 0, step 0, for `seed`.
pub fn rollout_key(seed: u64) -> pathint::rng::StreamKey {
    pathint::rng::StreamKey {
        seed,
        purpose: pathint::rng::Purpose::Rollout,
        episode: 0,
        step: 0,
        index: 0,
    }
}

/// Runs the `pathint` binary in the repository root (where scenario paths are relative to).
pub fn pathint<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pathint"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs")
}

/// Fetches example-robot-data (the Panda, the UR5) with `robots/tools/fetch_example_robot_data.py`
/// once per test binary; it needs pip and the package registry, as CI has.
pub fn fetch_example_robot_data() {
    static FETCH: std::sync::Once = std::sync::Once::new();
    FETCH.call_once(|| run_fetch(&[]));
}

/// Fetches every robot of example-robot-data (`--all`), once per test binary (the tests run
/// in parallel, and two unpacks of one tree would race).
pub fn fetch_all_example_robot_data() {
    static FETCH: std::sync::Once = std::sync::Once::new();
    FETCH.call_once(|| run_fetch(&["--all"]));
}

fn run_fetch(args: &[&str]) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new("python3")
        .arg(root.join("robots/tools/fetch_example_robot_data.py"))
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "fetching example-robot-data failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The one JSON object a successful command printed; fails with its stderr otherwise.
pub fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

/// `run SCENARIO --episodes N --sampler S --threads T --json`: its episodes, each with an
/// object error, without their wall-clock timings (what 1 and 2 threads must agree on).
pub fn pushing_episodes(
    path: &str,
    episodes: usize,
    sampler: &str,
    threads: &str,
) -> serde_json::Value {
    let n = episodes.to_string();
    let out = pathint(&[
        "run",
        path,
        "--episodes",
        &n,
        "--sampler",
        sampler,
        "--threads",
        threads,
        "--json",
    ]);
    let mut v = json(&out);
    for e in v["episodes"].as_array_mut().unwrap() {
        let e = e.as_object_mut().unwrap();
        assert!(e.contains_key("object_error") && e.contains_key("object_settle_time"));
        e.retain(|k, _| !k.ends_with("_ms") && k != "deadline_misses");
    }
    v["episodes"].clone()
}

/// `run SCENARIO --episodes 1` refuses the scenario: exit 2, `needle` in the message, no
/// panic (`case` names it in a failure).
pub fn refuses_to_run(path: &str, case: &str, needle: &str) {
    let out = pathint(&["run", path, "--episodes", "1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{case}: {stderr}");
    assert!(
        stderr.contains(needle),
        "{case}: expected `{needle}` in {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Standard normal CDF.
pub fn phi_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// No obstacle, b = 0, phi = x^2/2 at tf: `psi = sqrt(l/(l+nu T)) exp(-x^2/(2(l+nu T)))`.
pub fn free_log_psi(x: f64, lambda: f64, nu: f64, t_to_go: f64) -> f64 {
    let s = lambda + nu * t_to_go;
    0.5 * (lambda / s).ln() - x * x / (2.0 * s)
}

/// Optimal control of the free problem: `u = nu d/dx log psi = -nu x / (lambda + nu T)`.
pub fn free_control(x: f64, lambda: f64, nu: f64, t_to_go: f64) -> f64 {
    -nu * x / (lambda + nu * t_to_go)
}

/// A slit wall at `t1` (time to the wall from now), openings `(a, b)`, then free diffusion
/// for `t2` with end cost `weight x^2/2` (`weight = 0`: no end cost). Returns `log psi`:
/// the Gaussian `N(y | x, nu t1)` integrated over the openings against `psi(y, t1)`.
pub fn slit_log_psi(
    x: f64,
    lambda: f64,
    nu: f64,
    t1: f64,
    t2: f64,
    openings: &[(f64, f64)],
    weight: f64,
) -> f64 {
    let s1 = nu * t1;
    if weight == 0.0 {
        let p: f64 = openings
            .iter()
            .map(|(a, b)| phi_cdf((b - x) / s1.sqrt()) - phi_cdf((a - x) / s1.sqrt()))
            .sum();
        return p.ln();
    }
    // psi(y, t1) = sqrt(l/s2) exp(-y^2/(2 s2)) with s2 = (l + w nu t2)/w, after rescaling.
    let s2 = lambda / weight + nu * t2;
    let s = s1 * s2 / (s1 + s2);
    let m = x * s2 / (s1 + s2);
    let mass: f64 = openings
        .iter()
        .map(|(a, b)| phi_cdf((b - m) / s.sqrt()) - phi_cdf((a - m) / s.sqrt()))
        .sum();
    0.5 * ((lambda / weight) / s2).ln() + 0.5 * (s / s1).ln() - x * x / (2.0 * (s1 + s2))
        + mass.ln()
}

/// Delayed choice, slits of vanishing width at +-1: `u = (tanh(x/(nu T)) - x)/T`.
pub fn delayed_choice_control(x: f64, nu: f64, t_to_go: f64) -> f64 {
    ((x / (nu * t_to_go)).tanh() - x) / t_to_go
}

/// A first-order slit scenario: the particle moves along x at 1 m/s, y is actuated, a wall of
/// half thickness `half` at x = t1 has the given openings. `end` appends task keys.
pub fn slit_scenario(
    nu: f64,
    r: f64,
    t1: f64,
    duration: f64,
    openings: &[(f64, f64)],
    terminal: Option<f64>,
    samples: usize,
) -> Scenario {
    let half = 1e-5;
    let mut text = format!(
        "name = \"slit_test\"\n[plant]\ntype = \"point_mass\"\nradius = 1e-5\ncontrol = \"velocity\"\n\
         actuated = [\"y\"]\ndrift = [1.0, 0.0, 0.0]\n[noise]\nnu = {nu}\nR = {r}\n[task]\n\
         duration = {duration}\ndt = 0.02\n"
    );
    if let Some(w) = terminal {
        text += &format!(
            "terminal_cost = {{ type = \"quadratic\", axes = [\"y\"], target = [0.0], weight = {w} }}\n"
        );
    }
    // Wall pieces between and around the openings.
    let mut edges = vec![-1000.0];
    for (a, b) in openings {
        edges.push(*a);
        edges.push(*b);
    }
    edges.push(1000.0);
    for pair in edges.chunks(2) {
        let (lo, hi) = (pair[0], pair[1]);
        text += &format!(
            "[[obstacle]]\nshape = \"box\"\ncenter = [{t1}, {}, 0.0]\nhalf_extents = [{half}, {}, 1.0]\n",
            0.5 * (lo + hi),
            0.5 * (hi - lo)
        );
    }
    text += &format!("[controller]\nsamples = {samples}\nsampler = \"naive\"\nseed = 1\n");
    Scenario::parse(&text, Path::new("slit_test.toml")).expect("test scenario is valid")
}

pub fn controller(scenario: &Scenario) -> Controller<PointMass> {
    Controller::new(
        scenario.point_mass_problem().unwrap(),
        scenario.settings.clone(),
    )
    .unwrap()
}

pub fn state(scenario: &Scenario, position: [f64; 3]) -> PlantState {
    scenario.start_state(Some(position))
}

pub fn bundled(name: &str) -> Scenario {
    Scenario::load(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name),
    )
    .unwrap()
}

/// Closed-form Laplace approximation of the slit problem: one piecewise-linear action
/// minimiser per opening (straight to the best point of the opening at t1, then the optimal
/// free path to the end cost `weight y^2/2` after `t2`). Returns `(J_laplace, actions)`.
pub fn slit_laplace(
    x: f64,
    r: f64,
    t1: f64,
    t2: f64,
    openings: &[(f64, f64)],
    weight: f64,
) -> (f64, Vec<f64>) {
    // After the wall: min_z r/2 (z-y)^2/t2 + w z^2/2 = c y^2/2 with c = w (r/t2) / (r/t2 + w).
    let c = weight * (r / t2) / (r / t2 + weight);
    let actions: Vec<f64> = openings
        .iter()
        .map(|&(a, b)| {
            // r/2 (y-x)^2/t1 + c y^2/2 is minimised at y = x (r/t1)/(r/t1 + c), clamped.
            let y = (x * (r / t1) / (r / t1 + c)).clamp(a, b);
            0.5 * r * (y - x).powi(2) / t1 + 0.5 * c * y * y
        })
        .collect();
    let lambda = r; // nu = 1 in the slit tests
    let min = actions.iter().cloned().fold(f64::INFINITY, f64::min);
    let sum: f64 = actions.iter().map(|s| (-(s - min) / lambda).exp()).sum();
    (min - lambda * sum.ln(), actions)
}

/// Property-test cases per test: `PROPTEST_CASES`, or `default`.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// A property-test runner with a fixed seed: the same cases on every run.
pub fn runner(cases: u32) -> proptest::test_runner::TestRunner {
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

/// A small delayed-choice sweep (5 values of nu, 3 states, 2000 rollouts each; under a
/// second): the sharded-study tests' sweep.
pub const SMALL_SWEEP: [&str; 12] = [
    "sweep",
    "scenarios/delayed_choice.toml",
    "--param",
    "noise.nu",
    "--values",
    "0.5,0.8,1,1.25,2",
    "--states",
    "-0.5,0,0.5",
    "--time",
    "1",
    "--samples",
    "2000",
];

/// The wall-clock fields of a report: everything else must agree exactly.
pub const WALL_CLOCK: [&str; 6] = [
    "median_step_ms",
    "p90_step_ms",
    "p99_step_ms",
    "max_step_ms",
    "deadline_misses",
    "warmup_ms",
];

/// `v` without its wall-clock fields, and how many it had.
fn timeless(v: &serde_json::Value, dropped: &mut usize) -> serde_json::Value {
    match v {
        serde_json::Value::Object(m) => {
            let mut kept = serde_json::Map::new();
            for (k, v) in m {
                if WALL_CLOCK.contains(&k.as_str()) {
                    *dropped += 1;
                } else {
                    kept.insert(k.clone(), timeless(v, dropped));
                }
            }
            serde_json::Value::Object(kept)
        }
        serde_json::Value::Array(a) => {
            serde_json::Value::Array(a.iter().map(|v| timeless(v, dropped)).collect())
        }
        other => other.clone(),
    }
}

/// The first path at which two JSON values differ.
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    match (a, b) {
        (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
            for k in x.keys().chain(y.keys()) {
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => {
                        if let Some(d) = first_difference(p, q, &format!("{at}.{k}")) {
                            return Some(d);
                        }
                    }
                    _ => return Some(format!("{at}.{k} is in one only")),
                }
            }
            None
        }
        (serde_json::Value::Array(x), serde_json::Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| first_difference(p, q, &format!("{at}[{i}]"))),
        _ => (a != b).then(|| format!("{at}: {a} against {b}")),
    }
}

pub fn assert_same_but_timings(whole: &serde_json::Value, merged: &serde_json::Value, what: &str) {
    let (mut n, mut m) = (0, 0);
    let (a, b) = (timeless(whole, &mut n), timeless(merged, &mut m));
    assert_eq!(n, m, "{what}: the same timing fields");
    if let Some(d) = first_difference(&a, &b, what) {
        panic!("the merged output differs from the unsharded one at {d}");
    }
}

/// `steps` steps of slot 0 of `batch` from `start` under a constant `input`, with the states
/// (the start first).
pub fn simulate<B: pathint::plant::RolloutBatch>(
    batch: &mut B,
    start: &PlantState,
    input: &[f64],
    steps: usize,
) -> Vec<PlantState> {
    batch.restore(0, start);
    let mut out = vec![start.clone()];
    let mut s = start.clone();
    for _ in 0..steps {
        batch.apply(0, input);
        batch.step();
        batch.read(0, &mut s);
        out.push(s.clone());
    }
    out
}

/// Writes `text` to `name` in the tests' temporary folder: its path.
pub fn write_temp(name: &str, text: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}
