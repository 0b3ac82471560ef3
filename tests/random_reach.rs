//! Reaching tasks nobody tuned: robot, control mode, start and target drawn at random (seeded),
//! with every setting the scenario does not name at its default.
//!
//! A draw: one of arm7 (bundled), the Panda and the UR5 (example-robot-data, fetched as in
//! tests/real_robots.rs); joint velocity or joint torque control (torque with the robot's
//! gravity compensation); a start within 0.25 rad of each joint's ready value; a target
//! configuration within 0.6 rad of the start's, whose tool point is 8 to 25 cm from the start's
//! and at least 15 cm above the floor. Both configurations are inside the joint limits and free
//! of self-collision, so the target is reachable within 1 s at the robots' speed limits (2 to
//! 3.1 rad/s). The task: the tool point to the target in 1 s, `phi = 150 |p - target|^2`, with
//! the bundled arm scenarios' noise (`nu = 0.003` on velocities, `0.03` on accelerations,
//! `lambda = 0.0006`, so that the end spread `sqrt(lambda / weight)` is 1.4 mm).

mod common;
use common::{fetch_example_robot_data, pathint, rollout_key};
use pathint::plant::PlantState;
use pathint::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;
use std::path::{Path, PathBuf};

struct Robot {
    name: &'static str,
    urdf: &'static str,
    joints: &'static [&'static str],
    ready: &'static [f64],
    tool: &'static str,
    extra: &'static str,
    /// Whether draws may drive it in torque control (with `nu = { acceleration = 0.03 }`).
    torque: bool,
}

const PANDA_READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

const ROBOTS: [Robot; 3] = [
    Robot {
        name: "arm7",
        urdf: "robots/arm7_description/urdf/arm7.urdf",
        joints: &[
            "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7",
        ],
        ready: &PANDA_READY,
        tool: "arm7_tcp",
        extra: "self_collision_ignore = [[\"link5\", \"link7\"]]",
        torque: true,
    },
    Robot {
        name: "panda",
        urdf: "robots/example-robot-data/robots/panda_description/urdf/panda.urdf",
        joints: &[
            "panda_joint1",
            "panda_joint2",
            "panda_joint3",
            "panda_joint4",
            "panda_joint5",
            "panda_joint6",
            "panda_joint7",
        ],
        ready: &PANDA_READY,
        tool: "panda_hand_tcp",
        extra: "locked = [\"panda_finger_joint1\"]",
        torque: true,
    },
    Robot {
        name: "ur5",
        urdf: "robots/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
        joints: &[
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
        ready: &[0.0, -1.571, 1.571, -1.571, -1.571, 0.0],
        tool: "tool0",
        extra: "",
        torque: true,
    },
];

/// Two more real arms, of example-robot-data, that no bundled scenario uses: Unitree's Z1
/// (its gripper locked: it starts at its limit) and UFactory's xArm7. The xArm7 is drawn in
/// velocity control only: its URDF damps every joint at 5 to 10 N m s over link inertias of
/// 0.01 to 0.1 kg m^2 (time constants of 1 to 20 ms), so acceleration noise of 0.03 moves it a
/// few millimetres in a second, and the optimal control of a drawn torque reach stops 3 to 4 cm
/// short (ESS above 90%, the same with 1000 rollouts: the objective's answer, not a sampler's).
const MORE_ROBOTS: [Robot; 2] = [
    Robot {
        name: "z1",
        urdf: "robots/example-robot-data/robots/z1_description/urdf/z1.urdf",
        joints: &["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"],
        ready: &[0.0, 1.5, -1.5, 0.0, 0.0, 0.0],
        tool: "gripperStator",
        extra: "locked = [\"jointGripper\"]",
        torque: true,
    },
    Robot {
        name: "xarm7",
        urdf: "robots/example-robot-data/robots/xarm_description/urdf/xarm7.urdf",
        joints: &[
            "joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7",
        ],
        ready: &[0.0, 0.3, 0.0, 1.2, 0.0, 0.9, 0.0],
        tool: "link_eef",
        extra: "",
        torque: false,
    },
];

/// A random offset of length at most `r` (uniform in the ball).
fn glam_offset(rng: &mut ChaCha8Rng, r: f32) -> parry3d::math::Vector {
    loop {
        let v = parry3d::math::Vector::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.length() <= 1.0 {
            return v * r;
        }
    }
}

/// A drawn task: the scenario file written, and what it is, for the report.
struct Drawn {
    path: PathBuf,
    summary: String,
    torque: bool,
}

/// A killing set of a drawn task.
#[derive(Clone, Copy)]
enum Obstacle {
    Ball { center: [f32; 3], radius: f64 },
    Box { center: [f32; 3], half: [f64; 3] },
}

impl Obstacle {
    /// Its `[[obstacle]]` table, grown by `margin` (m) on every side, with the default
    /// clearance (`None`) or the one given.
    fn toml(&self, margin: f64, clearance: Option<f64>) -> String {
        let table = match self {
            Self::Ball { center: c, radius } => format!(
                "[[obstacle]]\nshape = \"ball\"\nradius = {}\ncenter = [{}, {}, {}]\n",
                radius + margin,
                c[0],
                c[1],
                c[2]
            ),
            Self::Box { center: c, half: h } => format!(
                "[[obstacle]]\nshape = \"box\"\nhalf_extents = [{}, {}, {}]\ncenter = [{}, {}, {}]\n",
                h[0] + margin,
                h[1] + margin,
                h[2] + margin,
                c[0],
                c[1],
                c[2]
            ),
        };
        match clearance {
            Some(c) => format!("{table}clearance = {c}\n"),
            None => table,
        }
    }
}

/// Where a drawn task's obstacles go.
#[derive(Clone, Copy)]
enum Placement {
    /// None.
    Free,
    /// A ball of this radius halfway along the straight line from the start's tool point to
    /// the target, clear of the arm by 3 cm at the start and at the target configuration.
    Halfway(f64),
    /// One to three balls (radius 1 to 3 cm) or boxes (half sides 1 to 2.5 cm), each centred
    /// 30 to 70% of the way along the straight line and up to 3 cm off it, clear of the arm by
    /// 2 cm at the start and at the target configuration; and in half of the draws a table
    /// (30 by 30 cm, 4 cm thick) under the middle of the path, its top 6 to 12 cm below the
    /// lower of the two tool points, on which every box stands (its bottom on the table top,
    /// its top where it was drawn).
    Scattered,
}

fn scenario_text(
    robot: &Robot,
    torque: bool,
    start: &[f64],
    target: [f32; 3],
    obstacles: &[Obstacle],
    margin: f64,
    clearance: Option<f64>,
) -> String {
    let start: Vec<String> = robot
        .joints
        .iter()
        .zip(start)
        .map(|(j, q)| format!("{j} = {q}"))
        .collect();
    let (control, nu) = if torque {
        (
            "control = \"torque\"\ngravity_compensation = true",
            "{ acceleration = 0.03 }",
        )
    } else {
        ("control = \"velocity\"", "0.003")
    };
    let mut text = format!(
        "name = \"random_reach\"\n[plant]\ntype = \"urdf\"\nurdf = \"{urdf}\"\n{control}\n\
         start = {{ {start} }}\n{extra}\n[noise]\nnu = {nu}\nlambda = 0.0006\n[task]\n\
         duration = 1.0\ndt = 0.02\nterminal_cost = {{ type = \"reach\", link = \"{tool}\", \
         target = [{x}, {y}, {z}], weight = 300.0 }}\n",
        urdf = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(robot.urdf)
            .display(),
        start = start.join(", "),
        extra = robot.extra,
        tool = robot.tool,
        x = target[0],
        y = target[1],
        z = target[2],
    );
    for o in obstacles {
        let _ = write!(text, "{}", o.toml(margin, clearance));
    }
    text
}

/// Draws tasks until one passes the checks above, with obstacles placed as `placement` says.
fn draw(rng: &mut ChaCha8Rng, index: usize, placement: Placement) -> Drawn {
    draw_among(rng, index, placement, &ROBOTS.iter().collect::<Vec<_>>())
}

/// [`draw`] among the given robots.
fn draw_among(
    rng: &mut ChaCha8Rng,
    index: usize,
    placement: Placement,
    robots: &[&Robot],
) -> Drawn {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join(format!("random_reach_{index}.toml"));
    loop {
        let robot = robots[rng.random_range(0..robots.len())];
        let torque = robot.torque && rng.random_bool(0.5);
        let start: Vec<f64> = robot
            .ready
            .iter()
            .map(|q| q + rng.random_range(-0.25..0.25))
            .collect();
        let goal: Vec<f64> = start
            .iter()
            .map(|q| q + rng.random_range(-0.6..0.6))
            .collect();
        let parse = |text: &str| Scenario::parse(text, &path).ok();
        let Some(scenario) = parse(&scenario_text(
            robot,
            torque,
            &start,
            [0.4, 0.0, 0.4],
            &[],
            0.0,
            None,
        )) else {
            continue; // the start is outside the joint limits
        };
        let problem = scenario.arm_problem().expect("an arm");
        let arm = &problem.plant;
        let state = |q: &[f64]| -> PlantState {
            let named: Vec<(String, f64)> = robot
                .joints
                .iter()
                .map(|j| j.to_string())
                .zip(q.iter().copied())
                .collect();
            arm.state_at(&named).expect("the robot's joints")
        };
        let (s0, s1) = (state(&start), state(&goal));
        // Inside the limits and free of self-collision, both.
        if [&s0, &s1].iter().any(|s| problem.check_start(s).is_err()) {
            continue;
        }
        let tool = arm.model().link_index(robot.tool).expect("the tool link");
        let (p0, p1) = (
            arm.link_poses(&s0)[tool].translation,
            arm.link_poses(&s1)[tool].translation,
        );
        let distance = (p1 - p0).length();
        if !(0.08..=0.25).contains(&distance) || p1.z < 0.15 {
            continue;
        }
        let target = p1.to_array();
        let (obstacles, margin) = match placement {
            Placement::Free => (Vec::new(), 0.0),
            Placement::Halfway(radius) => (
                vec![Obstacle::Ball {
                    center: ((p0 + p1) / 2.0).to_array(),
                    radius,
                }],
                0.03,
            ),
            Placement::Scattered => {
                let count = rng.random_range(1..=3);
                let mut obstacles: Vec<Obstacle> = (0..count)
                    .map(|_| {
                        let along = p0 + (p1 - p0) * rng.random_range(0.3f32..0.7);
                        let off = glam_offset(rng, 0.03);
                        let center = (along + off).to_array();
                        if rng.random_bool(0.5) {
                            Obstacle::Ball {
                                center,
                                radius: rng.random_range(0.01..0.03),
                            }
                        } else {
                            Obstacle::Box {
                                center,
                                half: [0; 3].map(|_| rng.random_range(0.01..0.025)),
                            }
                        }
                    })
                    .collect();
                if rng.random_bool(0.5) {
                    let top = p0.z.min(p1.z) - rng.random_range(0.06f32..0.12);
                    for o in &mut obstacles {
                        if let Obstacle::Box { center, half } = o {
                            let upper = center[2] + half[2] as f32;
                            center[2] = 0.5 * (upper + top);
                            half[2] = 0.5 * (upper - top) as f64;
                        }
                    }
                    let middle = (p0 + p1) / 2.0;
                    obstacles.push(Obstacle::Box {
                        center: [middle.x, middle.y, top - 0.02],
                        half: [0.15, 0.15, 0.02],
                    });
                }
                (obstacles, 0.02)
            }
        };
        if !obstacles.is_empty() {
            let grown = parse(&scenario_text(
                robot,
                torque,
                &start,
                target,
                &obstacles,
                margin,
                Some(0.0),
            ))
            .expect("parsed before");
            let grown = grown.arm_problem().expect("an arm");
            if [&s0, &s1].iter().any(|s| grown.check_start(s).is_err()) {
                continue;
            }
        }
        std::fs::write(
            &path,
            scenario_text(robot, torque, &start, target, &obstacles, 0.0, None),
        )
        .expect("the test writes its scenario");
        let on_table = obstacles
            .iter()
            .any(|o| matches!(o, Obstacle::Box { half, .. } if half[0] == 0.15));
        let summary = format!(
            "{} {}, {:.0} cm, {} obstacles{}",
            robot.name,
            if torque { "torque" } else { "velocity" },
            100.0 * distance,
            obstacles.len() - usize::from(on_table),
            if on_table { " and a table" } else { "" }
        );
        return Drawn {
            path,
            summary,
            torque,
        };
    }
}

/// `run DRAWN --episodes 1 --json` with its own seed: the episode's survival, end error (m),
/// median ESS fraction and median control step (ms).
fn run(drawn: &Drawn, seed: usize) -> (bool, f64, f64, f64) {
    let report = run_json(drawn, seed, 1, &[]);
    let e = &report["episodes"][0];
    (
        e["survived"] == true,
        e["reach_error"].as_f64().unwrap_or(f64::INFINITY),
        e["median_ess_fraction"].as_f64().unwrap(),
        report["summary"]["median_step_ms"].as_f64().unwrap(),
    )
}

/// `run DRAWN --episodes EPISODES --seed SEED --json` with further arguments.
fn run_json(drawn: &Drawn, seed: usize, episodes: usize, extra: &[&str]) -> serde_json::Value {
    let seed = seed.to_string();
    let episodes = episodes.to_string();
    let mut args = vec![
        "run",
        drawn.path.to_str().unwrap(),
        "--episodes",
        &episodes,
        "--seed",
        &seed,
        "--json",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let out = pathint(&args);
    assert!(
        out.status.success(),
        "{}: {}",
        drawn.summary,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Eight drawn reaches (seed 2026): each survives and ends within 2 cm, with the median ESS
/// over its control steps at least 10% of the rollouts: what the bundled arm_reach,
/// panda_reach and ur5_reach are held to.
#[test]
fn random_reaches_end_within_2_cm_with_healthy_weights() {
    fetch_example_robot_data();
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let mut table = String::new();
    let mut failed = Vec::new();
    for k in 0..8 {
        let drawn = draw(&mut rng, k, Placement::Free);
        let (survived, error, ess, ms) = run(&drawn, k + 1);
        let _ = writeln!(
            table,
            "{k}: {}: survived {survived}, error {:.1} mm, median ESS {:.0}%, {ms:.0} ms a step",
            drawn.summary,
            1e3 * error,
            100.0 * ess
        );
        if !(survived && error < 0.02 && ess >= 0.1) {
            failed.push(k);
        }
    }
    println!("{table}");
    assert!(failed.is_empty(), "draws {failed:?} failed:\n{table}");
}

/// The Laplace search on torque-driven reaches: the bundled arm_reach_torque and three drawn
/// ones (seed 31, the velocity draws skipped). Its best mode, the action's minimiser, has an
/// action below what an end error of 2 cm alone would cost (`w/2 (2 cm)^2`, 0.06 with the
/// weight 300 of these tasks), and so ends within 2 cm: at the minimiser the end cost
/// balances the control cost of the last bit of the way, which leaves about a millimetre and
/// an action of 0.003 to 0.01 here. A torque arm's noise, `nu = s M^2`, spans four orders of
/// magnitude between shoulder and wrist; searched in plain torques instead of the noise's
/// units, arm_reach_torque's search stalled at an action of 0.26, on a path that took the
/// closed loop 5.8 cm from its target.
#[test]
fn the_laplace_search_reaches_torque_driven_targets() {
    use pathint::laplace::{LaplaceSettings, laplace};
    fetch_example_robot_data();
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut cases = vec![(
        "arm_reach_torque (bundled)".to_string(),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/arm_reach_torque.toml"),
    )];
    while cases.len() < 4 {
        let drawn = draw(&mut rng, 100 + cases.len(), Placement::Free);
        if drawn.torque {
            cases.push((drawn.summary, drawn.path));
        }
    }
    let mut table = String::new();
    let mut failed = Vec::new();
    for (k, (summary, path)) in cases.iter().enumerate() {
        let scenario = Scenario::load(path).expect("a scenario");
        let problem = scenario.arm_problem().expect("an arm");
        let start = scenario.start_state(None);
        let steps = problem.rollout_steps(0.0, None).expect("a horizon");
        let key = rollout_key(1);
        let found = laplace(
            &problem,
            &start,
            steps,
            &[],
            &LaplaceSettings::default(),
            key,
        );
        let best = found
            .modes
            .iter()
            .min_by(|a, b| a.action.total_cmp(&b.action))
            .expect("a mode");
        let reach = problem.costs.reach.as_ref().expect("a reach task");
        let tool = problem
            .plant
            .model()
            .link_index(&reach.link)
            .expect("the tool");
        let end = problem
            .plant
            .link_poses(best.states.last().expect("an end state"))[tool];
        let error = (0..3)
            .map(|i| (end.translation[i] as f64 - reach.target[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let _ = writeln!(
            table,
            "{k}: {summary}: {} modes, best action {:.4}, end {:.1} mm from the target",
            found.modes.len(),
            best.action,
            1e3 * error
        );
        if best.action >= 0.5 * reach.weight * 0.02f64.powi(2) || error >= 0.02 {
            failed.push(k);
        }
    }
    println!("{table}");
    assert!(failed.is_empty(), "cases {failed:?} failed:\n{table}");
}

/// The same draws with a ball of radius 2 cm in the straight way (halfway, 3 cm clear of the
/// arm at both ends), twelve of them (seed 7), one episode each, every setting at its
/// default: none dies (the ball gets the arms' default clearance, 1 cm, docs/theory.md,
/// Clearance) and at least 11 of the 12 end within 2 cm (the last run: 12 of 12, 1.7 to
/// 9.3 mm). About 25 s; docs/urdf_arms.md quotes the table it prints.
#[test]
fn random_reaches_around_a_ball() {
    fetch_example_robot_data();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut reached, mut deaths) = (0, 0);
    for k in 0..12 {
        let drawn = draw(&mut rng, 100 + k, Placement::Halfway(0.02));
        let started = std::time::Instant::now();
        let (survived, error, ess, ms) = run(&drawn, k + 1);
        reached += usize::from(survived && error < 0.02);
        deaths += usize::from(!survived);
        println!(
            "{k}: {}: survived {survived}, error {:.1} mm, median ESS {:.0}%, {ms:.0} ms a step, {:.0} s",
            drawn.summary,
            1e3 * error,
            100.0 * ess,
            started.elapsed().as_secs_f64()
        );
    }
    println!("{reached} of 12 within 2 cm, {deaths} deaths");
    assert_eq!(deaths, 0, "{deaths} of 12 died");
    assert!(reached >= 11, "{reached} of 12 within 2 cm");
}

/// One episode of a `run` report.
struct Outcome {
    survived: bool,
    /// Survived and ended within 2 cm.
    reached: bool,
    /// End error (m; infinite if the report has none).
    error: f64,
    cost: f64,
}

impl Outcome {
    /// The episode in a table: its end error in mm, or that it died.
    fn mark(&self) -> String {
        if self.survived {
            format!("{:.1}", 1e3 * self.error)
        } else {
            "dead".to_string()
        }
    }
}

/// The episodes of a `run` report.
fn outcomes(report: &serde_json::Value) -> Vec<Outcome> {
    report["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let survived = e["survived"] == true;
            let error = e["reach_error"].as_f64().unwrap_or(f64::INFINITY);
            Outcome {
                survived,
                reached: survived && error < 0.02,
                error,
                cost: e["cost"].as_f64().unwrap_or(f64::INFINITY),
            }
        })
        .collect()
}

/// What [`past_obstacles`] counts over its draws.
struct Study {
    table: String,
    episodes: usize,
    deaths: usize,
    reached: usize,
    nominal_deaths: usize,
    nominal_reached: usize,
    /// Paired cost differences, default - nominal, where both reached.
    differences: Vec<f64>,
}

impl Study {
    /// Mean and standard error of the paired cost differences.
    fn paired(&self) -> (f64, f64) {
        let n = self.differences.len() as f64;
        let mean = self.differences.iter().sum::<f64>() / n;
        let var = self
            .differences
            .iter()
            .map(|d| (d - mean).powi(2))
            .sum::<f64>()
            / (n - 1.0);
        (mean, (var / n).sqrt())
    }

    /// The claim: no death, at least `reached` episodes within 2 cm, and with `against_nominal`
    /// the default at least as good as `nominal` on the same noise (as many within 2 cm, no
    /// more deaths, and its mean paired cost difference not above `nominal`'s by more than
    /// two standard errors).
    fn assert_holds(&self, reached: usize, against_nominal: bool) {
        let table = &self.table;
        assert_eq!(self.deaths, 0, "{table}");
        assert!(self.reached >= reached, "{table}");
        if against_nominal {
            let (mean, se) = self.paired();
            assert!(self.reached >= self.nominal_reached, "{table}");
            assert!(self.deaths <= self.nominal_deaths, "{table}");
            assert!(mean <= 2.0 * se, "{table}");
        }
    }
}

/// `draws` reaches past obstacles ([`Placement::Scattered`], seed `seed`), the five robots
/// in turn (draw `k` the `k mod 5`-th: the robots' checks accept their draws at different
/// rates, and a free choice gave arm7 six of ten), `episodes` each with every controller
/// setting at its default and `extra` arguments, and the same episodes (same plant noise)
/// with `--sampler nominal`.
fn past_obstacles(seed: u64, draws: usize, episodes: usize, extra: &[&str]) -> Study {
    fetch_example_robot_data();
    let robots: Vec<&Robot> = ROBOTS.iter().chain(&MORE_ROBOTS).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut study = Study {
        table: String::new(),
        episodes: 0,
        deaths: 0,
        reached: 0,
        nominal_deaths: 0,
        nominal_reached: 0,
        differences: Vec::new(),
    };
    let nominal_args: Vec<&str> = extra
        .iter()
        .copied()
        .chain(["--sampler", "nominal"])
        .collect();
    for k in 0..draws {
        let robot = robots[k % robots.len()];
        let drawn = draw_among(&mut rng, 200 + k, Placement::Scattered, &[robot]);
        let adaptive = run_json(&drawn, k + 1, episodes, extra);
        let nominal = run_json(&drawn, k + 1, episodes, &nominal_args);
        let (a, b) = (outcomes(&adaptive), outcomes(&nominal));
        study.episodes += a.len();
        study.deaths += a.iter().filter(|o| !o.survived).count();
        study.reached += a.iter().filter(|o| o.reached).count();
        study.nominal_deaths += b.iter().filter(|o| !o.survived).count();
        study.nominal_reached += b.iter().filter(|o| o.reached).count();
        for (x, y) in a.iter().zip(&b) {
            if x.reached && y.reached {
                study.differences.push(x.cost - y.cost);
            }
        }
        let s = &adaptive["summary"];
        let _ = writeln!(
            study.table,
            "{k}: {}: default {}, nominal {}; step ms median {:.0}, p99 {:.0}, max {:.0}; \
             median ESS {:.1}%",
            drawn.summary,
            a.iter().map(Outcome::mark).collect::<Vec<_>>().join(" "),
            b.iter().map(Outcome::mark).collect::<Vec<_>>().join(" "),
            s["median_step_ms"].as_f64().unwrap(),
            s["p99_step_ms"].as_f64().unwrap(),
            s["max_step_ms"].as_f64().unwrap(),
            100.0 * s["median_ess_fraction"].as_f64().unwrap(),
        );
    }
    let (mean, se) = study.paired();
    let _ = writeln!(
        study.table,
        "default: {} deaths, {} of {} within 2 cm; nominal: {} deaths, {} within 2 cm; paired \
         cost difference default - nominal {mean:.4} +- {se:.4} over {} episodes",
        study.deaths,
        study.reached,
        study.episodes,
        study.nominal_deaths,
        study.nominal_reached,
        study.differences.len()
    );
    println!("{}", study.table);
    study
}

/// Reaches past obstacles nobody placed by hand (seed 26): ten drawn tasks, two for each of
/// five real arms, the Z1 and the xArm7 among them (run by no bundled scenario), each with
/// one to three balls or boxes near the straight path, half of them with the boxes standing
/// on a table ([`Placement::Scattered`]), every setting but the task at its default (no
/// clearance given: an arm's obstacles get [`pathint::cost::ARM_CLEARANCE`]), one episode
/// each, the true plant at the model's noise. None may touch an obstacle, and at least 9 of
/// the 10 must end within 2 cm (the study below asks 28 of 30). And the default sampler must
/// be at least as good as `nominal` on the same plant noise (the same seed gives both the
/// same noise): as many episodes within 2 cm, no more deaths, and where both reach its mean
/// paired cost difference not above `nominal`'s by more than two standard errors.
#[test]
fn random_reaches_past_obstacles_never_touch_them() {
    past_obstacles(26, 10, 1, &[]).assert_holds(9, true);
}

/// The claim at full size, on other draws (seed 27): ten draws, three episodes each, 0 deaths
/// and at least 28 of 30 within 2 cm, and the default no worse than `nominal` as above.
/// docs/urdf_arms.md quotes its table.
#[test]
#[ignore = "a study of about 20 minutes; run with --ignored"]
fn random_reaches_past_obstacles_never_touch_them_on_more_draws() {
    past_obstacles(27, 10, 3, &[]).assert_holds(28, true);
}

/// The same draws under `--realtime` (draws sized to `controller.deadline_ms` on the wall
/// clock, so its numbers depend on the machine and its load): 0 deaths and at least 28 of 30
/// within 2 cm. docs/urdf_arms.md quotes its table.
#[test]
#[ignore = "a study of about 10 minutes on the wall clock; run with --ignored on a quiet machine"]
fn random_reaches_past_obstacles_never_touch_them_in_real_time() {
    past_obstacles(27, 10, 3, &["--realtime"]).assert_holds(28, false);
}
