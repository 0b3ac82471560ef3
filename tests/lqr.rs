//! The LQR expansion around a path includes the reach cost: an arm's feedback is not zero, and
//! following it shrinks the spread of the end cost under the plant's noise.

mod common;
use common::{bundled, rollout_key};
use pathint::lqr::linear_law;
use pathint::rollout::{self, RolloutRequest};
use pathint::sampler::{Component, Proposal};

fn spread(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// arm_reach from its start pose, held still (zero drift): the feedback of the expansion
/// around that path is non-zero in the last step, and with it the end cost of 200 noisy
/// rollouts spreads less than a third as much as without it (the tool is held near its
/// path's end instead of wandering 5 cm; measured: 0.15 of it). A sample standard deviation
/// of 200 values is within about 5% of its own, so a feedback without effect (ratio 1) would
/// be many standard errors from a third.
#[test]
fn reach_costs_give_an_arm_feedback_that_holds_the_tool() {
    let scenario = bundled("arm_reach.toml");
    let problem = scenario.arm_problem().unwrap();
    let start = scenario.start_state(None);
    let steps = 50;
    let m = 7;
    let path = vec![start.clone(); steps + 1];
    let law = linear_law(&problem, &path, &vec![0.0; steps * m], None, None);
    let n = start.q.len() + start.v.len();
    let last = &law.feedback.gains[(steps - 1) * m * n..];
    let norm = last.iter().map(|g| g * g).sum::<f64>().sqrt();
    println!("last step's gain norm {norm:.2}");
    assert!(
        norm > 1.0,
        "the reach cost was not expanded: gain norm {norm}"
    );
    let key = rollout_key(1);
    let end_costs = |proposal: &Proposal| -> Vec<f64> {
        let request = RolloutRequest {
            start: &start,
            steps,
            proposal,
            samples: 200,
            key,
            kept_inputs: 1,
            keep_paths: false,
            keep_states: false,
        };
        rollout::sample(&problem, &request)
            .iter()
            .filter(|r| r.alive())
            .map(|r| r.state_cost)
            .collect()
    };
    let free = end_costs(&Proposal::naive());
    let held = end_costs(
        &Proposal::mixture(vec![Component {
            feedback: Some(law.feedback.clone()),
            ..Component::open_loop(vec![0.0; steps * m], 1.0)
        }])
        .unwrap(),
    );
    let (a, b) = (spread(&free), spread(&held));
    println!("end cost spread: free {a:.4}, with the feedback {b:.4}");
    assert!(b < a / 3.0, "free {a}, held {b}");
}

/// The proposal barrier: the expansion around a path that passes a few centimetres from a
/// killing set steps the path away from it. arm7 held still at its start pose, a 2 cm ball
/// placed along +y from a point 10 cm above the tool centre point (at the hand) until the
/// arm's clearance to it is between 1.5 and 3 cm (searched in 5 mm steps), the reach target at the start's own tool point (so that the
/// smooth costs ask for no step at all): without the barrier the Newton step leaves the path
/// where it is (its clearance changes by less than a millimetre); with it, the noise-free
/// path of the stepped controls ends farther from the ball than it started, by at least a
/// millimetre.
#[test]
fn the_proposal_barrier_steps_a_path_away_from_a_killing_set() {
    use pathint::plant::Plant;
    let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("robots/arm7_description/urdf/arm7.urdf");
    let text = |ball_y: f64, ball_z: f64| {
        format!(
            "name = \"barrier\"\n[plant]\ntype = \"urdf\"\nurdf = \"{}\"\ncontrol = \"velocity\"\n\
             start = {{ joint2 = -0.785, joint4 = -2.356, joint6 = 1.571, joint7 = 0.785 }}\n\
             self_collision_ignore = [[\"link5\", \"link7\"]]\n[noise]\nnu = 0.003\n\
             lambda = 0.0006\n[task]\nduration = 0.5\ndt = 0.02\nterminal_cost = {{ type = \
             \"reach\", link = \"arm7_tcp\", target = [0.307, 0.0, 0.487], weight = 300.0 }}\n\
             [[obstacle]]\nshape = \"ball\"\nradius = 0.02\ncenter = [0.307, {ball_y}, {ball_z}]\n",
            urdf.display()
        )
    };
    let at = |y: f64, z: f64| {
        let scenario = pathint::scenario::Scenario::parse(&text(y, z), &urdf).ok()?;
        let problem = scenario.arm_problem().ok()?;
        let start = scenario.start_state(None);
        problem.check_start(&start).ok()?;
        Some((problem, start))
    };
    let clearance = |problem: &pathint::problem::Problem<pathint::plant::UrdfArm>,
                     s: &pathint::plant::PlantState| {
        let poses = problem.plant.probe_poses_at(s);
        problem
            .costs
            .hazards
            .clearance(problem.probes(), &poses, &poses, 1.0)
    };
    let (problem, start, before) = (0..60)
        .filter_map(|i| {
            let (problem, start) = at(0.02 + 0.005 * i as f64, 0.587)?;
            let d = clearance(&problem, &start);
            (0.015..0.03).contains(&d).then_some((problem, start, d))
        })
        .next()
        .expect("a ball 1.5 to 3 cm from the arm");
    let steps = 25;
    let m = problem.channels();
    let path = vec![start.clone(); steps + 1];
    let held = vec![0.0; steps * m];
    let end_clearance = |barrier: Option<f64>| {
        let law = linear_law(&problem, &path, &held, barrier, None);
        let moved = pathint::laplace::noise_free_path(&problem, &start, steps, &law.feedforward);
        assert_eq!(moved.len(), steps + 1, "the stepped path survives");
        clearance(&problem, &moved[steps])
    };
    let (plain, barred) = (end_clearance(None), end_clearance(Some(0.1)));
    println!(
        "clearance {before:.4} m at the start; after the step {plain:.4} without the barrier, {barred:.4} with it"
    );
    assert!((plain - before).abs() < 1e-3, "{plain} vs {before}");
    assert!(barred > before + 1e-3, "{barred} vs {before}");
}

/// The expansion around a path with the plant's models given (the adaptive sampler's carry
/// reuses its step's) is the expansion that makes them: the same gains, feedforward and
/// covariances, bit for bit; models of another horizon are not used (the law is the fresh one).
#[test]
fn given_models_expand_as_the_ones_made() {
    let scenario = bundled("arm_reach.toml");
    let problem = scenario.arm_problem().unwrap();
    let start = scenario.start_state(None);
    let (steps, m) = (20, 7);
    let path = vec![start.clone(); steps + 1];
    let drift = vec![0.0; steps * m];
    let made = linear_law(&problem, &path, &drift, None, None);
    let given = linear_law(&problem, &path, &drift, None, Some(made.models.clone()));
    let same = |a: &pathint::lqr::LinearLaw, b: &pathint::lqr::LinearLaw| {
        a.feedback.gains == b.feedback.gains
            && a.feedforward == b.feedforward
            && a.covariance == b.covariance
    };
    assert!(same(&made, &given), "given models changed the law");
    assert!(std::sync::Arc::ptr_eq(&made.models, &given.models));
    let short = linear_law(
        &problem,
        &path[..steps],
        &drift[..(steps - 1) * m],
        None,
        None,
    );
    let refused = linear_law(&problem, &path, &drift, None, Some(short.models.clone()));
    assert_eq!(refused.models.len(), steps);
    assert!(same(&made, &refused), "models of another horizon were used");
}
