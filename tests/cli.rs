//! The command line: JSON output, determinism across thread counts, clear errors.

mod common;
use common::{json, pathint};
use std::path::Path;
use std::process::Output;

fn write(name: &str, text: &str) -> String {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

/// A clean failure: exit code 2, a message on stderr, no panic trace.
fn assert_input_error(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(needle), "expected `{needle}` in: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn estimate_json_has_every_field() {
    let v = json(&pathint(&[
        "estimate",
        "scenarios/double_slit.toml",
        "--start",
        "0,-5,0",
        "--samples",
        "2000",
        "--sampler",
        "naive",
        "--json",
    ]));
    for key in [
        "log_psi",
        "cost_to_go",
        "control",
        "ess",
        "alive_fraction",
        "std_error",
        "samples",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["samples"], 2000);
    assert_eq!(v["control"].as_array().unwrap().len(), 1);
}

#[test]
fn same_seed_gives_identical_output_for_any_thread_count() {
    let args = [
        "estimate",
        "scenarios/slits_3d.toml",
        "--samples",
        "3000",
        "--seed",
        "7",
        "--json",
    ];
    let one = pathint(&[&args[..], &["--threads", "1"]].concat());
    let two = pathint(&[&args[..], &["--threads", "2"]].concat());
    assert!(one.status.success() && two.status.success());
    assert_eq!(one.stdout, two.stdout);
    // Closed loop too (without the wall-clock fields).
    let run = [
        "run",
        "scenarios/double_slit.toml",
        "--samples",
        "300",
        "--episodes",
        "2",
        "--json",
    ];
    let strip = |o: &Output| {
        let mut v = json(o);
        for e in v["episodes"].as_array_mut().unwrap() {
            for wall_clock in common::WALL_CLOCK {
                e.as_object_mut().unwrap().remove(wall_clock);
            }
        }
        v["episodes"].clone()
    };
    let a = strip(&pathint(&[&run[..], &["--threads", "1"]].concat()));
    let b = strip(&pathint(&[&run[..], &["--threads", "2"]].concat()));
    assert_eq!(a, b);
}

const BASE: &str =
    "name = \"t\"\n[plant]\ntype = \"point_mass\"\nradius = 0.01\nactuated = [\"y\", \"z\"]\n";

#[test]
fn noise_condition_violation_is_rejected() {
    let path = write(
        "noise_condition.toml",
        &format!(
            "{BASE}[noise]\nnu = 1.0\nR = [[1.0, 0.0], [0.0, 2.0]]\n[task]\nduration = 1.0\ndt = 0.1\n"
        ),
    );
    let out = pathint(&["estimate", &path]);
    assert_input_error(&out, "R nu = lambda I");
    assert_input_error(&out, "noise.R");
}

#[test]
fn bad_input_gives_clear_errors() {
    let cases = [
        (
            "bad_toml.toml",
            "name = \"t\"\n[plant\n".to_string(),
            "line",
        ),
        (
            "unknown_key.toml",
            format!(
                "{BASE}colour = \"red\"\n[noise]\nnu = 1.0\nlambda = 1.0\n[task]\nduration = 1.0\ndt = 0.1\n"
            ),
            "colour",
        ),
        (
            "negative_nu.toml",
            format!("{BASE}[noise]\nnu = -1.0\nlambda = 1.0\n[task]\nduration = 1.0\ndt = 0.1\n"),
            "noise.nu",
        ),
        (
            "bad_dt.toml",
            format!("{BASE}[noise]\nnu = 1.0\nlambda = 1.0\n[task]\nduration = 1.0\ndt = 0.3\n"),
            "task.dt",
        ),
    ];
    for (name, text, needle) in cases {
        let out = pathint(&["estimate", &write(name, &text)]);
        assert_input_error(&out, needle);
    }
    // The line of the offending key is named.
    let out = pathint(&[
        "estimate",
        &write(
            "negative_nu.toml",
            &format!("{BASE}[noise]\nnu = -1.0\nlambda = 1.0\n[task]\nduration = 1.0\ndt = 0.1\n"),
        ),
    ]);
    assert_input_error(&out, "negative_nu.toml:7:");
    assert_input_error(
        &pathint(&["estimate", "no/such/file.toml"]),
        "no/such/file.toml",
    );
    assert_input_error(
        &pathint(&["estimate", "scenarios/double_slit.toml", "--time", "5"]),
        "time",
    );
    assert_input_error(
        &pathint(&[
            "estimate",
            "scenarios/double_slit.toml",
            "--sampler",
            "magic",
        ]),
        "magic",
    );
}

/// Closed loop from the shadow of the left opening (200 rollouts a step, 40 episodes) against
/// the exact continuous-time control on the same plant noise: survival not below the exact
/// control's by more than 3 standard errors of the paired per-episode difference (one-sided,
/// 0.13% at any seed if the two were equal), and the survivors' mean cost within 15% of the
/// exact J(-5, 0) = 1.104.
#[test]
fn closed_loop_double_slit_survives_at_near_optimal_cost() {
    let out = pathint(&[
        "run",
        "scenarios/double_slit.toml",
        "--start",
        "0,-5,0",
        "--episodes",
        "40",
        "--samples",
        "200",
        "--seed",
        "1",
        "--compare",
        "exact",
        "--json",
    ]);
    let v = json(&out);
    let s = &v["summary"];
    let cost = s["mean_cost_survivors"].as_f64().unwrap();
    let exact =
        -0.1 * common::slit_log_psi(-5.0, 0.1, 1.0, 1.0, 1.0, &[(-6.0, -4.0), (6.0, 8.0)], 1.0);
    let (mean, se) = paired_survival_difference(&v);
    assert!(
        mean >= -3.0 * se,
        "survival {} against the exact control's on the same noise: paired difference {mean} \
         (se {se})",
        s["survival_fraction"]
    );
    assert!(
        (cost - exact).abs() <= 0.15 * exact,
        "mean cost {cost} vs exact {exact}"
    );
    assert_eq!(v["episodes"].as_array().unwrap().len(), 40);
}

/// The mean and standard error of the per-episode survival difference, ours less the exact
/// control's, of a `run --compare exact --json` report.
fn paired_survival_difference(v: &serde_json::Value) -> (f64, f64) {
    let survived = |episodes: &serde_json::Value| -> Vec<f64> {
        episodes
            .as_array()
            .unwrap()
            .iter()
            .map(|e| f64::from(u8::from(e["survived"] == true)))
            .collect()
    };
    let (ours, theirs) = (survived(&v["episodes"]), survived(&v["exact"]["episodes"]));
    assert_eq!(ours.len(), theirs.len());
    let d: Vec<f64> = ours.iter().zip(&theirs).map(|(a, b)| a - b).collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let se = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    (mean, se)
}

/// The main job with the scenario's own settings (the default adaptive sampler) from `y = 0`,
/// four standard deviations from both openings, against the exact continuous-time control on
/// the same plant noise (40 episodes each): survival not below the exact control's by more
/// than 3 standard errors of the paired per-episode difference (one-sided, 0.13% at any seed
/// if the two were equal; with no differing episode, not below at all), the survivors' mean
/// cost within 10% of the exact J(0, 0) = 1.9454, and healthy weights.
#[test]
fn main_job_steers_through_from_y_0() {
    let v = json(&pathint(&[
        "run",
        "scenarios/double_slit.toml",
        "--episodes",
        "40",
        "--compare",
        "exact",
        "--json",
    ]));
    let s = &v["summary"];
    let survival = s["survival_fraction"].as_f64().unwrap();
    let cost = s["mean_cost_survivors"].as_f64().unwrap();
    let exact =
        -0.1 * common::slit_log_psi(0.0, 0.1, 1.0, 1.0, 1.0, &[(-6.0, -4.0), (6.0, 8.0)], 1.0);
    assert_eq!(v["episodes"].as_array().unwrap().len(), 40);
    let (mean, se) = paired_survival_difference(&v);
    assert!(
        mean >= -3.0 * se,
        "survival {survival} against the exact control's on the same noise: paired difference \
         {mean} (se {se})"
    );
    assert!(
        (cost - exact).abs() <= 0.1 * exact,
        "mean cost {cost} vs exact {exact}"
    );
    assert!(s["median_ess_fraction"].as_f64().unwrap() >= 0.1, "{s}");
}

/// Every rollout of a step dies (a wall without an opening): `run` counts it and goes on.
#[test]
fn run_survives_steps_where_every_rollout_dies() {
    let text = "name = \"closed\"\n[plant]\ntype = \"point_mass\"\nradius = 0.01\nactuated = [\"y\"]\ndrift = [1.0, 0.0, 0.0]\n\
                [noise]\nnu = 1.0\nlambda = 1.0\n[task]\nduration = 1.0\ndt = 0.05\n\
                [[obstacle]]\nshape = \"box\"\ncenter = [0.5, 0.0, 0.0]\nhalf_extents = [0.01, 100.0, 100.0]\n\
                [controller]\nsamples = 50\n";
    let v = json(&pathint(&[
        "run",
        &write("closed_wall.toml", text),
        "--json",
    ]));
    let e = &v["episodes"][0];
    assert_eq!(e["survived"], false);
    assert_eq!(e["cost"], "inf");
    assert!(e["dead_steps"].as_u64().unwrap() > 0, "{e}");
    assert_eq!(v["summary"]["survival_fraction"], 0.0);
}

#[test]
fn laplace_estimate_reports_modes() {
    let v = json(&pathint(&[
        "estimate",
        "scenarios/double_slit.toml",
        "--start",
        "0,2,0",
        "--sampler",
        "laplace",
        "--json",
    ]));
    assert_eq!(v["sampler"], "laplace");
    assert_eq!(v["modes"]["count"], 2, "{v}");
    let actions = v["modes"]["actions"].as_array().unwrap();
    assert!(actions[0].as_f64().unwrap() <= actions[1].as_f64().unwrap());
    let j_laplace = v["laplace_cost_to_go"].as_f64().unwrap();
    let j = v["cost_to_go"].as_f64().unwrap();
    // The paper's shift at x = 2: J_laplace - J_exact = -0.439; J itself is within its own
    // standard error band of the exact 2.8415.
    assert!((j_laplace - 2.4025).abs() < 0.02, "{j_laplace}");
    assert!(
        (j - 2.8415).abs() < 4.0 * v["std_error"].as_f64().unwrap().max(0.01),
        "{j}"
    );
}

#[test]
fn figure_slit_writes_picture_and_table() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let svg = dir.join("slit.svg");
    let csv = dir.join("slit.csv");
    let out = pathint(&[
        "figure",
        "slit",
        "scenarios/double_slit.toml",
        "--out",
        svg.to_str().unwrap(),
        "--table",
        csv.to_str().unwrap(),
        "--from",
        "-5",
        "--to",
        "5",
        "--points",
        "3",
        "--samples",
        "50",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let picture = std::fs::read_to_string(&svg).unwrap();
    assert!(
        picture.starts_with("<svg") && picture.contains("Laplace"),
        "{}",
        &picture[..200.min(picture.len())]
    );
    let table = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(
        lines[0],
        "x,exact,laplace,laplace_mc,laplace_mc_std_error,naive_mc,naive_alive_fraction"
    );
    assert_eq!(lines.len(), 4);
    // The exact column is the closed form: J(-5, 0) = 1.1043.
    let first: Vec<f64> = lines[1]
        .split(',')
        .map(|v| v.parse().unwrap_or(f64::INFINITY))
        .collect();
    assert_eq!(first[0], -5.0);
    assert!((first[1] - 1.1043).abs() < 1e-4, "{}", lines[1]);
    // A bad extension is a clean error.
    assert_input_error(
        &pathint(&[
            "figure",
            "slit",
            "scenarios/double_slit.toml",
            "--out",
            "x.jpg",
            "--points",
            "2",
        ]),
        ".svg or .png",
    );
}

#[test]
fn fig3_figures_are_drawn() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let a = dir.join("fig3.svg");
    let out = pathint(&[
        "figure",
        "delayed-choice",
        "scenarios/delayed_choice.toml",
        "--out",
        a.to_str().unwrap(),
        "--episodes",
        "1",
        "--samples",
        "200",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        std::fs::read_to_string(&a)
            .unwrap()
            .contains("deterministic control")
    );
    let b = dir.join("symmetry.svg");
    let out = pathint(&[
        "figure",
        "symmetry",
        "scenarios/delayed_choice.toml",
        "--out",
        b.to_str().unwrap(),
        "--times",
        "1,0.5",
        "--points",
        "3",
        "--samples",
        "2000",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::read_to_string(&b).unwrap().contains("closed form"));
    // A time off the dt grid is rejected before any sampling.
    assert_input_error(
        &pathint(&[
            "figure",
            "symmetry",
            "scenarios/delayed_choice.toml",
            "--out",
            "x.svg",
            "--times",
            "0.75",
        ]),
        "T = 0.75",
    );
}

/// Off a terminal (a log, CI) a long command writes a progress line to stderr every
/// PATHINT_PROGRESS_SECONDS (here 0.05 s, so that a one-second run shows several) and leaves
/// stdout to the report; `--quiet` silences it.
#[test]
fn progress_lines_go_to_stderr_unless_quiet() {
    let run = |quiet: bool| {
        let mut args = vec!["run", "scenarios/double_slit.toml", "--json"];
        if quiet {
            args.push("--quiet");
        }
        std::process::Command::new(env!("CARGO_BIN_EXE_pathint"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("PATHINT_PROGRESS_SECONDS", "0.05")
            .output()
            .unwrap()
    };
    let out = run(false);
    let report = json(&out);
    assert_eq!(report["episodes"].as_array().unwrap().len(), 1);
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("episode 1/1, step "))
        .collect();
    assert!(lines.len() >= 2, "stderr: {err}");
    assert!(lines.iter().all(|l| l.ends_with(" s)")), "{lines:?}");
    let quiet = run(true);
    json(&quiet);
    assert!(
        !String::from_utf8_lossy(&quiet.stderr).contains("episode"),
        "{}",
        String::from_utf8_lossy(&quiet.stderr)
    );
}

/// `controller.deadline_ms`: `run` counts the control steps slower than it, per episode and in
/// the summary, and reports the step times' quantiles in order. A deadline of a nanosecond is
/// missed by every step and one of a day by none; a deadline that is not a positive number is
/// refused.
#[test]
fn run_counts_the_steps_that_miss_the_deadline() {
    let source = std::fs::read_to_string("scenarios/free_diffusion.toml").unwrap();
    let with = |deadline: &str| {
        let text = source.replace(
            "[controller]",
            &format!("[controller]\ndeadline_ms = {deadline}"),
        );
        assert_ne!(text, source, "the scenario has a [controller] table");
        write(&format!("deadline_{}.toml", deadline.len()), &text)
    };
    for (deadline, all_missed) in [("1e-6", true), ("8.64e7", false)] {
        let v = json(&pathint(&[
            "run",
            &with(deadline),
            "--episodes",
            "2",
            "--samples",
            "50",
            "--json",
        ]));
        let s = &v["summary"];
        let steps = s["steps"].as_u64().unwrap();
        assert!(steps > 0);
        let misses = s["deadline_misses"].as_u64().unwrap();
        assert_eq!(misses, if all_missed { steps } else { 0 }, "{s}");
        let per_episode: u64 = v["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["deadline_misses"].as_u64().unwrap())
            .sum();
        assert_eq!(per_episode, misses);
        let q: Vec<f64> = [
            "median_step_ms",
            "p90_step_ms",
            "p99_step_ms",
            "max_step_ms",
        ]
        .iter()
        .map(|k| s[k].as_f64().unwrap())
        .collect();
        assert!(q.windows(2).all(|w| w[0] <= w[1]), "{q:?}");
        assert_eq!(
            s["deadline_ms"].as_f64().unwrap(),
            deadline.parse::<f64>().unwrap()
        );
    }
    let out = pathint(&["run", &with("-5"), "--episodes", "1"]);
    assert_input_error(&out, "controller.deadline_ms");
}

/// A time on the grid within rounding of `t_f` leaves no step to sample: `estimate` and
/// `sweep` refuse it with exit 2 (it panicked in the Laplace search and in the rollouts'
/// slicing, and an arm printed "200 rollouts of 0 steps" with a standard error of 0).
#[test]
fn a_time_that_leaves_no_step_is_refused() {
    for (scenario, time) in [
        ("scenarios/double_slit.toml", "1.999999999"),
        ("scenarios/arm_reach.toml", "0.999999999"),
    ] {
        for sampler in ["adaptive", "naive", "laplace"] {
            let out = pathint(&[
                "estimate",
                scenario,
                "--time",
                time,
                "--sampler",
                sampler,
                "--samples",
                "10",
            ]);
            assert_input_error(&out, "leaves no time step");
        }
    }
    let out = pathint(&[
        "sweep",
        "scenarios/double_slit.toml",
        "--time",
        "1.999999999",
        "--param",
        "noise.nu",
        "--values",
        "1,2",
        "--samples",
        "10",
    ]);
    assert_input_error(&out, "leaves no time step");
}

/// `run --realtime` paces the plant on the wall clock and reports what lateness cost; the
/// pre-start plan is reported, and `controller.warmup_ms = 0` turns it off (a negative
/// budget is refused).
#[test]
fn realtime_runs_report_their_pre_start_plan_and_late_controls() {
    let source = std::fs::read_to_string("scenarios/free_diffusion.toml").unwrap();
    let with = |key: &str, name: &str| {
        let text = source.replace("[controller]", &format!("[controller]\n{key}"));
        write(name, &text)
    };
    let v = json(&pathint(&[
        "run",
        "scenarios/free_diffusion.toml",
        "--episodes",
        "2",
        "--samples",
        "50",
        "--realtime",
        "--json",
    ]));
    let s = &v["summary"];
    let (late, held) = (
        s["late_controls"].as_u64().unwrap(),
        s["held_steps"].as_u64().unwrap(),
    );
    assert!(held >= late, "{s}");
    assert!(s["warmup_ms"].as_f64().unwrap() > 0.0, "{s}");
    for e in v["episodes"].as_array().unwrap() {
        assert!(e["late_controls"].as_u64().is_some() && e["held_steps"].as_u64().is_some());
    }
    let off = json(&pathint(&[
        "run",
        &with("warmup_ms = 0", "warmup_off.toml"),
        "--samples",
        "50",
        "--json",
    ]));
    assert_eq!(off["summary"]["warmup_ms"].as_f64(), Some(0.0));
    assert_eq!(off["summary"]["late_controls"].as_u64(), Some(0));
    let bad = pathint(&["run", &with("warmup_ms = -1", "warmup_bad.toml"), "--json"]);
    assert_input_error(&bad, "controller.warmup_ms");
}

/// The readable report's episode table adds up: on a push (which has a running cost), each
/// row's `cost` is `control + running + terminal` to the four decimals printed (so within
/// 2e-4 of the sum of the rounded parts), the columns say what they count (`all-dead`, not
/// `dead`), and one episode's standard error is `n/a`, not `inf`.
#[test]
fn the_readable_episode_table_adds_up() {
    let out = pathint(&[
        "run",
        "scenarios/cylinder_push.toml",
        "--episodes",
        "1",
        "--quiet",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let header = text
        .lines()
        .find(|l| l.trim_start().starts_with("episode survived"))
        .unwrap_or_else(|| panic!("a table header in:\n{text}"));
    let columns: Vec<&str> = header.split_whitespace().collect();
    assert_eq!(
        columns[..8],
        [
            "episode", "survived", "cost", "control", "running", "terminal", "steps", "all-dead"
        ],
        "{header}"
    );
    let row: Vec<f64> = text
        .lines()
        .skip_while(|l| *l != header)
        .nth(1)
        .expect("a row")
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    // episode, cost, control, running, terminal, ... (`true` is not a number).
    let (cost, parts) = (row[1], row[2] + row[3] + row[4]);
    assert!(row[3] > 0.0, "a push has a running cost: {row:?}");
    assert!(
        (cost - parts).abs() <= 2e-4,
        "{cost} against {parts}: {text}"
    );
    assert!(
        text.contains("(std error n/a: fewer than two survivors)"),
        "{text}"
    );
    assert!(!text.contains("std error inf"), "{text}");
}

/// `--set KEY=VALUE` sets a scenario key as if the file said it: the double slit with
/// `controller.samples=20` runs exactly as a copy of the file that says so (the same JSON,
/// timings aside), an unknown key is refused by the file's own check, and a key into an
/// array of tables is refused by name, each with exit code 2.
#[test]
fn set_overrides_a_scenario_key_as_the_file_would() {
    let text = std::fs::read_to_string("scenarios/double_slit.toml").unwrap();
    assert!(
        text.contains("samples = "),
        "the test edits controller.samples"
    );
    let edited: String = text
        .lines()
        .map(|l| {
            if l.trim_start().starts_with("samples = ") {
                "samples = 20".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let copy = write("double_slit_20.toml", &edited);
    let strip = |mut v: serde_json::Value| {
        for e in v["episodes"].as_array_mut().unwrap() {
            let e = e.as_object_mut().unwrap();
            e.retain(|k, _| !k.contains("ms") && k != "deadline_misses");
        }
        v["episodes"].clone()
    };
    let by_set = json(&pathint(&[
        "run",
        "scenarios/double_slit.toml",
        "--set",
        "controller.samples=20",
        "--json",
        "--quiet",
    ]));
    let by_file = json(&pathint(&["run", &copy, "--json", "--quiet"]));
    assert_eq!(strip(by_set), strip(by_file));
    let unknown = pathint(&[
        "run",
        "scenarios/double_slit.toml",
        "--set",
        "noise.lamda=1",
    ]);
    assert_input_error(&unknown, "unknown field `lamda`");
    let array = pathint(&[
        "run",
        "scenarios/double_slit.toml",
        "--set",
        "obstacle.radius=1",
    ]);
    assert_input_error(&array, "`obstacle` is an array");
}
