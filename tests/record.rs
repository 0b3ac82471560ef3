//! Rerun recordings, read back with the official Rerun CLI of the same version (an independent
//! reader): `rerun rrd verify` must accept the file and `rerun rrd print` must list every
//! entity with one row per control step.
#![cfg(feature = "rerun")]

mod common;
use common::{json, pathint};
use pathint::record::{entity, probe_path, visual_path};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The Python SDK version that must read the files: the Rust SDK's own.
const RERUN_SDK: &str = "rerun-sdk==0.36.3";

/// The `rerun` CLI: `PATHINT_RERUN_CLI` (set by `.ci/run`), else a virtualenv under
/// `target/` that this test creates once with the pinned `rerun-sdk` from PyPI.
fn rerun_cli() -> &'static Path {
    static CLI: OnceLock<PathBuf> = OnceLock::new();
    CLI.get_or_init(|| {
        if let Some(p) = std::env::var_os("PATHINT_RERUN_CLI") {
            return PathBuf::from(p);
        }
        let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/rerun-venv");
        let cli = venv.join("bin/rerun");
        if !cli.exists() {
            let ok = |c: &mut Command| c.status().map(|s| s.success()).unwrap_or(false);
            assert!(
                ok(Command::new("python3").args(["-m", "venv"]).arg(&venv)),
                "cannot create a Python virtualenv at {}",
                venv.display()
            );
            assert!(
                ok(Command::new(venv.join("bin/pip")).args(["install", "-q", RERUN_SDK])),
                "cannot install {RERUN_SDK} (set PATHINT_RERUN_CLI to a rerun CLI instead)"
            );
        }
        cli
    })
}

fn rerun(args: &[&str], file: &Path) -> String {
    let out = Command::new(rerun_cli())
        .args(args)
        .arg(file)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .expect("the rerun CLI runs");
    assert!(
        out.status.success(),
        "rerun {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

/// Rows per (entity path, archetype) from `rerun rrd print` lines such as
/// `Chunk(..) with 3 rows (1008 B) - /world/rollouts - data columns: [LineStrips3D:strips]`.
fn rows(listing: &str) -> BTreeMap<(String, String), usize> {
    let mut out = BTreeMap::new();
    for line in listing.lines().filter(|l| l.starts_with("Chunk(")) {
        let n: usize = line
            .split(" with ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|n| n.parse().ok())
            .expect("a row count");
        let mut parts = line.split(" - ");
        let path = parts
            .nth(1)
            .expect("an entity path")
            .trim_start_matches('/');
        let columns = parts.next().unwrap_or_default();
        let archetype = columns
            .trim_start_matches("data columns: [")
            .split(':')
            .next()
            .unwrap_or_default();
        *out.entry((path.to_string(), archetype.to_string()))
            .or_insert(0) += n;
    }
    out
}

fn count(rows: &BTreeMap<(String, String), usize>, path: &str, archetype: &str) -> usize {
    rows.get(&(path.to_string(), archetype.to_string()))
        .copied()
        .unwrap_or(0)
}

fn record(name: &str, extra: &[&str]) -> (PathBuf, serde_json::Value) {
    record_scenario("scenarios/double_slit.toml", name, extra)
}

/// Runs `pathint run SCENARIO --json --record FILE EXTRA..`: the file and the JSON report.
fn record_scenario(scenario: &str, name: &str, extra: &[&str]) -> (PathBuf, serde_json::Value) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(name);
    let _ = std::fs::remove_file(&file);
    let path = file.to_str().expect("a UTF-8 path");
    let report = json(&pathint(
        &[&["run", scenario, "--json", "--record", path], extra].concat(),
    ));
    (file, report)
}

/// Checks the entities every recording has: one row per control step, the trajectory and the
/// plant also at the final state, and the slit wall's three boxes.
fn check_rows(file: &Path, steps: usize) -> BTreeMap<(String, String), usize> {
    let verify = rerun(&["rrd", "verify"], file);
    assert!(verify.contains("verified without error"), "{verify}");
    let rows = rows(&rerun(&["rrd", "print"], file));

    assert_eq!(
        count(&rows, entity::ROLLOUTS, "LineStrips3D"),
        steps,
        "{rows:?}"
    );
    // Where the drawn killed rollouts died: one row per step (empty when none died).
    assert_eq!(count(&rows, entity::DEATHS, "Points3D"), steps, "{rows:?}");
    // The layout's 3-D view comes with its camera (the blueprint store is in the file).
    assert!(
        rows.keys()
            .any(|(path, _)| path.ends_with("/EyeControls3D")),
        "{rows:?}"
    );
    // Trajectory and plant: the state of every step and the final one.
    assert_eq!(count(&rows, entity::TRAJECTORY, "LineStrips3D"), steps + 1);
    assert_eq!(count(&rows, &probe_path(0), "Transform3D"), steps + 1);
    for path in [
        entity::COST_TO_GO,
        entity::ESS,
        entity::ESS_LAST_DRAW,
        entity::PARETO_K,
        entity::ALIVE_FRACTION,
        entity::COST,
        "control/y",
    ] {
        assert_eq!(count(&rows, path, "Scalars"), steps, "{path}: {rows:?}");
    }
    // What the picture needs to read: the first step's rollouts and deaths (static), the
    // target point, the end of the horizon, and the stretch of the time axis.
    assert_eq!(count(&rows, entity::FIRST_ROLLOUTS, "LineStrips3D"), 1);
    assert_eq!(
        count(
            &rows,
            &format!("{}/deaths", entity::FIRST_ROLLOUTS),
            "Points3D"
        ),
        1
    );
    assert_eq!(count(&rows, entity::TARGET, "Points3D"), 1, "{rows:?}");
    assert_eq!(count(&rows, entity::HORIZON_END, "LineStrips3D"), 1);
    assert_eq!(count(&rows, "world", "Transform3D"), 1, "{rows:?}");
    // The three killing boxes of the slit wall, static (one row each).
    let obstacles: usize = (0..3)
        .map(|i| count(&rows, &format!("{}/box_{i}", entity::OBSTACLES), "Boxes3D"))
        .sum();
    assert_eq!(obstacles, 3, "{rows:?}");
    rows
}

#[test]
fn main_job_recording_reads_back_with_one_row_per_step() {
    // The README's main job: from y = 0 the plant dies at the wall (step 50), and so does
    // every rollout: J is infinite (plotted as a gap) but every row is there.
    let (file, report) = record("double_slit.rrd", &[]);
    let episode = &report["episodes"][0];
    assert_eq!(episode["survived"], false);
    let rows = check_rows(&file, episode["steps"].as_u64().unwrap() as usize);
    // Where it died is marked.
    assert_eq!(count(&rows, entity::EPISODE_DEATH, "Points3D"), 1);
}

#[test]
fn a_whole_episode_at_the_default_settings_stays_small() {
    // From the shadow of the lower opening this seed's plant gets through: 100 steps, 100
    // rollouts each, all drawn.
    let (file, report) = record("double_slit_100.rrd", &["--start", "0,-5,0", "--seed", "2"]);
    let episode = &report["episodes"][0];
    assert_eq!(episode["survived"], true);
    assert_eq!(episode["steps"], 100);
    check_rows(&file, 100);
    let size = std::fs::metadata(&file).unwrap().len();
    assert!(size < 20 << 20, "{size} bytes");
}

#[test]
fn laplace_modes_and_the_rollout_cap_are_recorded() {
    let (file, report) = record(
        "laplace.rrd",
        &[
            "--sampler",
            "laplace",
            "--start",
            "0,-5,0",
            "--seed",
            "2",
            "--samples",
            "60",
            "--record-rollouts",
            "10",
        ],
    );
    let steps = report["episodes"][0]["steps"].as_u64().unwrap() as usize;
    assert!(steps > 0);
    let rows = check_rows(&file, steps);
    assert_eq!(count(&rows, entity::LAPLACE, "LineStrips3D"), steps);
}

/// `--record-episode first-survivor` records the first episode that gets through, alone: at
/// seed 1 the main job's episode 0 dies at the wall (50 steps) and a later one survives (100).
#[test]
fn first_survivor_records_the_first_episode_that_gets_through() {
    let (file, report) = record(
        "first_survivor.rrd",
        &["--episodes", "3", "--record-episode", "first-survivor"],
    );
    let episodes = report["episodes"].as_array().unwrap();
    assert_eq!(episodes[0]["survived"], false, "{report}");
    let first = episodes
        .iter()
        .find(|e| e["survived"] == true)
        .expect("a survivor among 3 episodes at seed 1");
    let steps = first["steps"].as_u64().unwrap() as usize;
    assert_eq!(steps, 100);
    let rows = check_rows(&file, steps);
    assert_eq!(count(&rows, entity::EPISODE_DEATH, "Points3D"), 0);
}

#[test]
fn bad_recording_options_are_input_errors() {
    let run = |args: &[&str]| pathint(&[&["run", "scenarios/double_slit.toml"], args].concat());
    for (args, needle) in [
        (&["--record", "slit.txt"][..], "must end in .rrd"),
        (
            &["--record", "/no/such/dir/slit.rrd"][..],
            "/no/such/dir/slit.rrd",
        ),
        (
            &["--record", "x.rrd", "--record-episode", "1"][..],
            "--record-episode 1",
        ),
        (
            &["--record", "x.rrd", "--record-episode", "last"][..],
            "neither an episode index",
        ),
    ] {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn an_arm_recording_poses_every_link_every_step() {
    let (file, report) = record_scenario(
        "scenarios/arm_reach.toml",
        "arm_reach.rrd",
        &["--record-rollouts", "20"],
    );
    let steps = report["episodes"][0]["steps"].as_u64().unwrap() as usize;
    assert_eq!(steps, 50);
    assert!(rerun(&["rrd", "verify"], &file).contains("verified without error"));
    let rows = rows(&rerun(&["rrd", "print"], &file));
    // One collision probe per link of the arm7 (link0 .. link7), each posed every step.
    for i in 0..8 {
        assert_eq!(
            count(&rows, &probe_path(i), "Transform3D"),
            steps + 1,
            "probe {i}"
        );
    }
    // Its eight <visual> STL meshes, each drawn once and posed every step.
    for i in 0..8 {
        let shape = format!("{}/shape", visual_path(i));
        assert_eq!(count(&rows, &shape, "Mesh3D"), 1, "visual {i}: {rows:?}");
        assert_eq!(
            count(&rows, &visual_path(i), "Transform3D"),
            steps + 1,
            "visual {i}"
        );
    }
    assert_eq!(count(&rows, &visual_path(8), "Transform3D"), 0);
    assert_eq!(count(&rows, entity::ROLLOUTS, "LineStrips3D"), steps);
    assert_eq!(count(&rows, entity::TRAJECTORY, "LineStrips3D"), steps + 1);
    for j in 1..=7 {
        assert_eq!(count(&rows, &format!("control/joint{j}"), "Scalars"), steps);
    }
    assert_eq!(count(&rows, entity::COST_TO_GO, "Scalars"), steps);
    // The reach target is drawn; an arm has no drifting axis, so no horizon end and no
    // stretch.
    assert_eq!(count(&rows, entity::TARGET, "Points3D"), 1, "{rows:?}");
    assert_eq!(count(&rows, entity::HORIZON_END, "LineStrips3D"), 0);
    assert_eq!(count(&rows, "world", "Transform3D"), 0);
}

/// A pushing recording (cylinder_push cut to 1 s): the pusher and the cart drawn as bodies
/// (a shape each, posed every step and at the end), the cart's own path every step, its paths
/// along each step's drawn rollouts (beside the pusher's) and along the first step's, and the
/// target at the cart's goal.
#[test]
fn a_pushing_recording_draws_the_object_its_path_and_its_rollouts() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/cylinder_push.toml"),
    )
    .unwrap();
    assert!(text.contains("duration = 15.0"));
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record");
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("cylinder_push_1s.toml");
    std::fs::write(&scenario, text.replace("duration = 15.0", "duration = 1.0")).unwrap();
    let (file, report) = record_scenario(scenario.to_str().unwrap(), "cylinder_push.rrd", &[]);
    let steps = report["episodes"][0]["steps"].as_u64().unwrap() as usize;
    assert_eq!(steps, 50);
    assert!(rerun(&["rrd", "verify"], &file).contains("verified without error"));
    let rows = rows(&rerun(&["rrd", "print"], &file));
    for i in 0..2 {
        let shape = format!("{}/shape", visual_path(i));
        assert_eq!(count(&rows, &shape, "Cylinders3D"), 1, "body {i}: {rows:?}");
        assert_eq!(count(&rows, &visual_path(i), "Transform3D"), steps + 1);
    }
    let object = format!("{}/0", entity::OBJECT_PATHS);
    assert_eq!(count(&rows, &object, "LineStrips3D"), steps + 1, "{rows:?}");
    assert_eq!(
        count(
            &rows,
            &format!("{}/1", entity::OBJECT_PATHS),
            "LineStrips3D"
        ),
        0
    );
    assert_eq!(count(&rows, entity::ROLLOUTS, "LineStrips3D"), steps);
    assert_eq!(count(&rows, entity::OBJECT_ROLLOUTS, "LineStrips3D"), steps);
    assert_eq!(
        count(&rows, entity::FIRST_OBJECT_ROLLOUTS, "LineStrips3D"),
        1
    );
    assert_eq!(count(&rows, entity::TARGET, "Points3D"), 1, "{rows:?}");
}

/// A loop of the caller's own (the library API, as examples/embed.rs uses it): the
/// double-slit scenario's controller stepped 7 times by hand, each step recorded with
/// `Recorder::record_step`, and the recorder dropped without `end_at` (an early return): the
/// file holds every one of the 7 steps, rollouts included, and reads back.
#[test]
fn a_recorder_dropped_mid_loop_keeps_every_step_it_was_given() {
    use pathint::prelude::*;
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("dropped.rrd");
    let _ = std::fs::remove_file(&file);
    let scenario = Scenario::load(Path::new("scenarios/double_slit.toml")).unwrap();
    let problem = scenario.point_mass_problem().unwrap();
    // Cheap steps (one small draw each), so that the frames are still queued, in the bunch
    // the recorder hands its writer a few times a second, when it is dropped.
    let settings = scenario
        .settings
        .clone()
        .with_paths(true)
        .with_samples(16)
        .with_sampler(SamplerKind::Nominal)
        .with_warmup_ms(0.0);
    let mut controller = Controller::new(problem, settings).unwrap();
    let start = scenario.start_state(None);
    let steps = 7;
    {
        let mut recorder =
            Recorder::for_controller(&controller, "dropped", &start, Sink::File(file.clone()), 0)
                .unwrap();
        let mut state = start.clone();
        for k in 0..steps {
            let dt = controller.problem().dt;
            let outcome = controller.step(&state, k as f64 * dt).unwrap();
            recorder
                .record_step(controller.problem(), k, &state, &outcome, 0.0)
                .unwrap();
            // The forward motion only: the test is about the file, not the control.
            state.q[0] += state.v[0] * dt;
        }
    }
    let verify = rerun(&["rrd", "verify"], &file);
    assert!(verify.contains("verified without error"), "{verify}");
    let rows = rows(&rerun(&["rrd", "print"], &file));
    assert_eq!(
        count(&rows, entity::ROLLOUTS, "LineStrips3D"),
        steps,
        "{rows:?}"
    );
    assert_eq!(
        count(&rows, entity::COST_TO_GO, "Scalars"),
        steps,
        "{rows:?}"
    );
    assert_eq!(count(&rows, &probe_path(0), "Transform3D"), steps);
}
