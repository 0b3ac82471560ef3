//! The bundled 7-dof reaching task in closed loop, and its reproducibility.

use std::process::Command;

fn run(args: &[&str]) -> serde_json::Value {
    run_scenario("scenarios/arm_reach.toml", args)
}

fn run_scenario(scenario: &str, args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_pathint"))
        .args(["run", scenario, "--json"])
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn arm_reach_ends_within_2_cm_in_at_least_9_of_10_episodes() {
    // The acceptance command: `run scenarios/arm_reach.toml --episodes 10 --seed 1`.
    let report = run(&["--episodes", "10", "--seed", "1"]);
    let episodes = report["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 10);
    let errors: Vec<f64> = episodes
        .iter()
        .map(|e| e["reach_error"].as_f64().expect("a reach error"))
        .collect();
    let reached = episodes
        .iter()
        .zip(&errors)
        .filter(|(e, d)| e["survived"] == true && **d < 0.02)
        .count();
    assert!(reached >= 9, "reach errors {errors:?}");
}

#[test]
fn an_arm_episode_is_the_same_for_any_thread_count() {
    let one = run(&["--episodes", "2", "--seed", "3", "--threads", "1"]);
    let two = run(&["--episodes", "2", "--seed", "3", "--threads", "2"]);
    for (a, b) in one["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(two["episodes"].as_array().unwrap())
    {
        assert_eq!(a["cost"], b["cost"]);
        assert_eq!(a["reach_error"], b["reach_error"]);
    }
}

#[test]
fn arm_reach_around_obstacle_gets_past_the_ball_in_at_least_8_of_10_episodes() {
    let report = run_scenario(
        "scenarios/arm_reach_around_obstacle.toml",
        &["--episodes", "10", "--seed", "1"],
    );
    let episodes = report["episodes"].as_array().unwrap();
    // A plant that touched the ball did not survive; survivors never touched it.
    let reached: Vec<f64> = episodes
        .iter()
        .filter(|e| e["survived"] == true)
        .map(|e| e["reach_error"].as_f64().unwrap())
        .filter(|d| *d < 0.03)
        .collect();
    assert!(reached.len() >= 8, "{episodes:?}");
}
