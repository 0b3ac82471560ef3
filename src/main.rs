//! The `pathint` command line: parse, call the library, print.

use clap::{Args, Parser, Subcommand};
use pathint::controller::Controller;
use pathint::episode::{EpisodeEnd, EpisodeObserver, EpisodeReport, StepView, run_episode};
use pathint::error::{Error, Result};
use pathint::exact::SlitProblem;
use pathint::plant::{Plant, PlantState};
use pathint::problem::Problem;
use pathint::progress::Progress;
use pathint::report::Readable;
use pathint::sampler::{ExactSlit, SamplerKind};
use pathint::scenario::{ProblemTask, Scenario};
use pathint::summary::{
    BaselineReport, EstimateReport, ModesReport, RunReport, RunSummary, compare, summarize,
};
use std::path::PathBuf;
use std::process::ExitCode;

/// Path-integral stochastic optimal control (Kappen 2005) of Rapier-simulated plants.
#[derive(Parser)]
#[command(name = "pathint", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// No progress line on stderr (shown by every command that takes more than a second on
    /// a terminal, and every 10 s (PATHINT_PROGRESS_SECONDS) elsewhere).
    #[arg(long, global = true)]
    quiet: bool,
}

/// `--quiet` not given: long commands show how far they are on stderr.
static SHOW_PROGRESS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

fn progress(text: impl Into<String>) -> Progress {
    Progress::start(
        SHOW_PROGRESS.load(std::sync::atomic::Ordering::Relaxed),
        text,
    )
}

#[derive(Subcommand)]
enum Command {
    /// Estimate psi, the cost-to-go J = -lambda log psi and the optimal control at one state.
    Estimate(EstimateArgs),
    /// Run closed-loop episodes: the simulated plant, with its own noise, driven by the
    /// receding-horizon controller from t = 0 to the scenario's duration.
    Run(RunArgs),
    /// Estimate J and u over a grid of states for each value of a scenario parameter, and the
    /// slope du/dx at x = 0 (its sign change is the delayed-choice symmetry breaking).
    Sweep(SweepArgs),
    /// Draw one of the paper's figures from a scenario.
    #[command(subcommand)]
    Figure(FigureCommand),
    /// List a URDF's links and joints, its mass, and the world pose of one link at given joint
    /// values, as read back from the Rapier multibody.
    Inspect(InspectArgs),
}

#[derive(Args)]
struct InspectArgs {
    /// The robot (a .urdf file).
    urdf: PathBuf,
    /// A folder in which `package://NAME/...` meshes are looked up as NAME/...; repeatable.
    /// Also searched: each ROS_PACKAGE_PATH entry, the URDF's folder and the folders above.
    #[arg(long = "package-path", value_name = "DIR")]
    package_paths: Vec<PathBuf>,
    /// Joint values NAME=VALUE,... (rad or m); unset joints are at 0, or at the nearer limit
    /// when 0 is outside their limits. Values given outside the limits are used as given,
    /// with a warning.
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment)]
    q: Vec<(String, f64)>,
    /// The link whose world pose is reported (any link, frames on fixed joints too)
    /// [default: the tool frame: the end of the longest chain of revolute and continuous
    /// joints, as far along fixed joints as any; the file's last link if none].
    #[arg(long)]
    link: Option<String>,
    /// Vertex budget of mesh links' collision hulls, or `all` to keep them whole (as the
    /// scenario key plant.hull_vertices); each hull cut down is listed with how far its
    /// collision shape reaches beyond the mesh's hull.
    #[arg(long, value_name = "N|all", default_value_t = HullBudget(Some(pathint::plant::DEFAULT_HULL_VERTICES)), value_parser = parse_hull_budget)]
    hull_vertices: HullBudget,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// `--hull-vertices`: a budget, or `None` for whole hulls.
#[derive(Clone, Copy)]
struct HullBudget(Option<usize>);

impl std::fmt::Display for HullBudget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(n) => write!(f, "{n}"),
            None => write!(f, "all"),
        }
    }
}

fn parse_hull_budget(s: &str) -> std::result::Result<HullBudget, String> {
    let least = pathint::plant::hull::MIN_VERTICES;
    match s {
        "all" => Ok(HullBudget(None)),
        _ => match s.parse::<usize>() {
            Ok(n) if n >= least => Ok(HullBudget(Some(n))),
            _ => Err(format!(
                "expected a vertex budget of at least {least} or `all`"
            )),
        },
    }
}

fn parse_assignment(s: &str) -> std::result::Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=VALUE, got \"{s}\""))?;
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|_| format!("\"{value}\" is not a number"))?;
    if !value.is_finite() {
        return Err(format!("{name}: the value must be finite"));
    }
    Ok((name.trim().to_string(), value))
}

#[derive(Args)]
struct SweepArgs {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// The numeric key to sweep, by its dotted path (`noise.nu`, `task.duration`,
    /// `obstacle.1.center.0`).
    #[arg(long)]
    param: String,
    /// Its values, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    values: Vec<f64>,
    /// Positions on the actuated axis; the other axes sit where the drift carries the start
    /// by --time.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "-1.5,-1,-0.5,-0.25,0,0.25,0.5,1,1.5"
    )]
    states: Vec<f64>,
    /// Time of the states (s).
    #[arg(long, default_value_t = 0.0)]
    time: f64,
    /// Rollouts per estimate [default: the scenario's controller.samples].
    #[arg(long)]
    samples: Option<usize>,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// Print one JSON object on stdout instead of the readable report.
    #[arg(long)]
    json: bool,
    /// Also write the rows: CSV, or JSON if the name ends in .json.
    #[arg(long)]
    table: Option<PathBuf>,
}

#[derive(Subcommand)]
enum FigureCommand {
    /// Fig. 2: J(x, 0) against the start position on the actuated axis: exact (where the
    /// scenario has a closed form), Laplace, Laplace-guided and naive Monte Carlo.
    Slit(SlitArgs),
    /// Fig. 3: trajectories (top) and controls (bottom) of the path-integral (left) and the
    /// deterministic controller (right) on the same plant noise.
    DelayedChoice(DelayedChoiceArgs),
    /// J(x, T) - J(0, T) for several times T to the wall: one minimum for nu T > 1, two for
    /// nu T < 1 (closed form and Monte Carlo).
    Symmetry(SymmetryArgs),
}

#[derive(Args)]
struct DelayedChoiceArgs {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// The picture: a .svg or .png file.
    #[arg(long)]
    out: PathBuf,
    /// Episodes drawn (each with its own plant noise, shared by both controllers).
    #[arg(long, default_value_t = 3)]
    episodes: usize,
    /// Rollouts per control step of the path-integral controller.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Args)]
struct SymmetryArgs {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// The picture: a .svg or .png file.
    #[arg(long)]
    out: PathBuf,
    /// Times to the wall T (s), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,1.5,1,0.7,0.5")]
    times: Vec<f64>,
    /// First x of the grid.
    #[arg(long, default_value_t = -2.0, allow_hyphen_values = true)]
    from: f64,
    /// Last x of the grid.
    #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
    to: f64,
    /// Grid points.
    #[arg(long, default_value_t = 41)]
    points: usize,
    /// Rollouts per Monte Carlo estimate.
    #[arg(long, default_value_t = 20000)]
    samples: usize,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Args)]
struct SlitArgs {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// The picture: a .svg or .png file.
    #[arg(long)]
    out: PathBuf,
    /// Also write the numbers: CSV, or JSON if the name ends in .json.
    #[arg(long)]
    table: Option<PathBuf>,
    /// Rollouts per estimate, for both Monte Carlo curves.
    #[arg(long, default_value_t = 100)]
    samples: usize,
    /// First start position of the grid.
    #[arg(long, default_value_t = -10.0, allow_hyphen_values = true)]
    from: f64,
    /// Last start position of the grid.
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    to: f64,
    /// Number of grid points.
    #[arg(long, default_value_t = 41)]
    points: usize,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
}

#[derive(Args)]
struct Common {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// Start position X,Y,Z, overriding the scenario's (every axis, the forward one too).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    start: Option<[f64; 3]>,
    /// For an arm: start joint positions NAME=VALUE,... (rad or m), replacing those of the
    /// scenario's plant.start; joints not named keep theirs.
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment)]
    q: Vec<(String, f64)>,
    /// Rollouts per estimate or control step [default: the scenario's controller.samples].
    #[arg(long)]
    samples: Option<usize>,
    /// Proposal of the rollouts: adaptive (a feedback law refitted to its own weighted
    /// rollouts until their ESS reaches the target), naive (uncontrolled diffusion), nominal
    /// (drift along the warm start), laplace (a mixture of drifts along the deterministic
    /// action minimisers) or deterministic (no rollouts: the lambda -> 0 control)
    /// [default: the scenario's controller.sampler, itself adaptive by default].
    #[arg(long)]
    sampler: Option<String>,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads for the rollouts (results do not depend on it) [default: all cores].
    #[arg(long)]
    threads: Option<usize>,
    /// Print one JSON object on stdout instead of the readable report.
    #[arg(long)]
    json: bool,
    /// For a URDF scenario: a folder in which `package://NAME/...` meshes are looked up as
    /// NAME/..., before the scenario's own package_paths; repeatable.
    #[arg(long = "package-path", value_name = "DIR")]
    package_paths: Vec<PathBuf>,
}

#[derive(Args)]
struct EstimateArgs {
    #[command(flatten)]
    common: Common,
    /// Time of the state (s); rollouts run from it to the scenario's duration. Independent of
    /// --start: the slit particle at t = 1.5 is `--start 1.5,Y,0 --time 1.5`.
    #[arg(long, default_value_t = 0.0)]
    time: f64,
    /// Control sequence for the nominal sampler: a text file with one line per time step from
    /// --time on, each the comma-separated controls of the actuated channels. Steps past its
    /// end have zero drift.
    #[arg(long)]
    nominal: Option<PathBuf>,
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    common: Common,
    /// Number of episodes (each with independent plant and rollout noise).
    #[arg(long, default_value_t = 1)]
    episodes: usize,
    /// Also run a baseline controller on the same plant noise: `deterministic` (the
    /// lambda -> 0 control: the first control of the best Laplace mode, replanned every step;
    /// the mean |u| of both is compared) or `exact` (the closed form's optimal control, for a
    /// slit scenario that has one).
    #[arg(long, value_parser = ["deterministic", "exact"])]
    compare: Option<String>,
    /// Run as a robot would: every control step keeps controller.deadline_ms on the wall
    /// clock (its draws sized and stopped to fit; the estimate stays exact), and the plant
    /// advances at wall-clock rate, holding the previous control while a late one is
    /// computed. Results then depend on the machine's speed and load.
    #[arg(long)]
    realtime: bool,
    #[command(flatten)]
    record: RecordArgs,
}

/// Rerun recording of one episode (the path-integral controller's).
#[derive(Args)]
struct RecordArgs {
    /// Write a Rerun recording of one episode to this .rrd file (open it with `rerun FILE`).
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
    /// Stream the recording live to a Rerun viewer started from `rerun` on the PATH.
    #[arg(long, conflicts_with_all = ["record", "connect"])]
    spawn: bool,
    /// Stream the recording live to a running viewer: HOST:PORT or rerun+http://HOST:PORT/proxy.
    #[arg(long, value_name = "ADDR", conflicts_with = "record")]
    connect: Option<String>,
    /// At most this many rollouts drawn per step (the heaviest half and a random sample of
    /// the rest); the control always uses all of them.
    #[arg(long, value_name = "K", default_value_t = 100)]
    record_rollouts: usize,
    /// Which episode is recorded: its index (0-based), or `first-survivor`, the first episode
    /// that survives (run once more, with the same noise, once every episode has run; episode
    /// 0 when none survives).
    #[arg(long, value_name = "N|first-survivor", default_value = "0", value_parser = parse_record_episode)]
    record_episode: RecordEpisode,
}

/// Which episode a recording shows.
#[derive(Clone, Copy, Debug, PartialEq)]
enum RecordEpisode {
    /// This one (0-based).
    Index(usize),
    /// The first that survives.
    FirstSurvivor,
}

fn parse_record_episode(s: &str) -> std::result::Result<RecordEpisode, String> {
    if s == "first-survivor" {
        return Ok(RecordEpisode::FirstSurvivor);
    }
    s.parse()
        .map(RecordEpisode::Index)
        .map_err(|_| format!("`{s}` is neither an episode index (0, 1, ...) nor `first-survivor`"))
}

fn parse_vec3(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("\"{p}\" is not a number"))
        })
        .collect::<std::result::Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|a| a.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("expected three finite numbers X,Y,Z, got \"{s}\"")),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn dispatch(cli: Cli) -> Result<()> {
    SHOW_PROGRESS.store(!cli.quiet, std::sync::atomic::Ordering::Relaxed);
    match cli.command {
        Command::Estimate(a) => with_threads(a.common.threads, || estimate(&a)),
        Command::Run(a) => with_threads(a.common.threads, || run(&a)),
        Command::Sweep(a) => with_threads(a.threads, || sweep(&a)),
        Command::Figure(FigureCommand::Slit(a)) => with_threads(a.threads, || figure_slit(&a)),
        Command::Figure(FigureCommand::DelayedChoice(a)) => {
            with_threads(a.threads, || figure_delayed_choice(&a))
        }
        Command::Figure(FigureCommand::Symmetry(a)) => {
            with_threads(a.threads, || figure_symmetry(&a))
        }
        Command::Inspect(a) => inspect(&a),
    }
}

fn with_threads(threads: Option<usize>, job: impl FnOnce() -> Result<()> + Send) -> Result<()> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(Error::Input("--threads must be at least 1".into()));
        }
        builder = builder.num_threads(n);
    }
    let pool = builder
        .build()
        .map_err(|e| Error::Input(format!("cannot start the thread pool: {e}")))?;
    pool.install(job)
}

/// Loads the scenario and applies the command-line overrides.
fn scenario(common: &Common) -> Result<Scenario> {
    let mut scenario = Scenario::load_with(&common.scenario, &common.package_paths)?;
    for w in &scenario.warnings {
        eprintln!("warning: {w}");
    }
    if common.start.is_some() && !scenario.is_point_mass() {
        return Err(Error::Input(
            "--start X,Y,Z is a point mass's position; an arm starts at the scenario's \
             plant.start joint positions"
                .into(),
        ));
    }
    if !common.q.is_empty() {
        scenario.set_joint_start(&common.q)?;
    }
    let s = &mut scenario.settings;
    if let Some(n) = common.samples {
        if n == 0 {
            return Err(Error::Input("--samples must be at least 1".into()));
        }
        s.samples = n;
    }
    if let Some(name) = &common.sampler {
        s.sampler = SamplerKind::parse(name)?;
    }
    if let Some(seed) = common.seed {
        s.seed = seed;
    }
    Ok(scenario)
}

fn estimate(args: &EstimateArgs) -> Result<()> {
    scenario(&args.common)?.with_problem(args)
}

impl ProblemTask for &EstimateArgs {
    type Output = ();

    fn run<P: Plant>(self, scenario: &Scenario, problem: Problem<P>) -> Result<()> {
        estimate_with(self, scenario, problem)
    }
}

fn estimate_with<P: Plant>(
    args: &EstimateArgs,
    scenario: &Scenario,
    problem: Problem<P>,
) -> Result<()> {
    let start = scenario.start_state(args.common.start);
    let channels = scenario.channels();
    let mut controller = Controller::new(problem, scenario.settings.clone())?;
    if let Some(path) = &args.nominal {
        controller.set_plan(pathint::controller::read_plan(path, channels.len())?);
    }
    let line = progress(format!(
        "estimate: {} rollouts",
        controller.settings().samples
    ));
    let outcome = controller.estimate(&start, args.time)?;
    drop(line);
    let out = EstimateReport {
        scenario: &scenario.name,
        sampler: scenario.settings.sampler.name(),
        seed: scenario.settings.seed,
        time: args.time,
        state: &start.q,
        channels: &channels,
        estimate: &outcome.estimate,
        laplace_cost_to_go: outcome.laplace.as_ref().map(|l| l.cost_to_go),
        modes: outcome.laplace.as_ref().map(|l| ModesReport {
            count: l.modes.len(),
            actions: l.modes.iter().map(|m| m.action).collect(),
        }),
        fallback: outcome.fallback,
        draws: outcome.draws,
        control_window: controller.window(),
    };
    if args.common.json {
        println!(
            "{}",
            serde_json::to_string(&out).expect("estimates serialise")
        );
        return Ok(());
    }
    let e = &outcome.estimate;
    println!("scenario        {}", out.scenario);
    println!("state           q = {:?} at t = {}", start.q, args.time);
    println!(
        "sampler         {} ({} rollouts of {} steps, seed {})",
        out.sampler, e.samples, outcome.rollout_steps, out.seed
    );
    println!("log_psi         {}", Readable(e.log_psi, 6));
    println!(
        "cost_to_go      {} (std error {})",
        Readable(e.cost_to_go, 6),
        Readable(e.std_error, 6)
    );
    println!(
        "cost_to_go_bias {} (-lambda log of a noisy psi comes out high by about this)",
        Readable(e.cost_to_go_bias, 3)
    );
    for (i, name) in channels.iter().enumerate() {
        println!(
            "control {:<7} {} (std error {})",
            name,
            Readable(e.control[i], 6),
            Readable(e.control_std_error[i], 6)
        );
    }
    println!(
        "ess             {:.2}{}",
        e.ess,
        if e.reliable {
            String::new()
        } else {
            " (unreliable: below 10 the standard errors above mean little)".into()
        }
    );
    println!("alive_fraction  {:.6}", e.alive_fraction);
    if outcome.draws > 1 {
        println!(
            "draws           {} (the estimate combines the draws of fitted laws, see docs/theory.md)",
            outcome.draws
        );
    }
    if e.diverged > 0 {
        println!(
            "diverged        {} rollouts (state or cost stopped being finite; counted as dead)",
            e.diverged
        );
    }
    if let (Some(j), Some(modes)) = (out.laplace_cost_to_go, &out.modes) {
        println!(
            "laplace J       {j:.6} ({} modes, actions {:?})",
            modes.count, modes.actions
        );
    }
    if outcome.fallback {
        println!(
            "every rollout of the {} proposal died: rollouts were drawn again from the uncontrolled \
             diffusion (psi is then biased up by the chance that every proposal rollout dies)",
            out.sampler
        );
    }
    if outcome.all_dead {
        println!(
            "every rollout died: J is infinite for this sample; try more samples or another sampler"
        );
    }
    Ok(())
}

fn run(args: &RunArgs) -> Result<()> {
    if args.episodes == 0 {
        return Err(Error::Input("--episodes must be at least 1".into()));
    }
    let mut scenario = scenario(&args.common)?;
    scenario.settings.realtime = args.realtime;
    let start = scenario.start_state(args.common.start);
    let recording = recording(&args.record, args.episodes)?;
    let baseline = args.compare.as_deref();
    if baseline == Some("exact") && SlitProblem::of(&scenario).is_none() {
        return Err(Error::Input(format!(
            "--compare exact: {} has no closed form (a first-order point mass at constant \
             forward speed, one actuated axis, at most one thin wall of boxes, no running cost)",
            scenario.name
        )));
    }
    let episodes = run_episodes(&scenario, &start, args.episodes, None, recording.as_ref())?;
    let (deterministic, exact) = match baseline {
        Some("deterministic") => (
            Some(run_episodes(
                &scenario,
                &start,
                args.episodes,
                baseline,
                None,
            )?),
            None,
        ),
        Some(_) => (
            None,
            Some(run_episodes(
                &scenario,
                &start,
                args.episodes,
                baseline,
                None,
            )?),
        ),
        None => (None, None),
    };
    let total_steps = (scenario.duration / scenario.dt).round() as usize;
    let deadline_ms = scenario.settings.deadline_ms(scenario.dt);
    let comparison = deterministic
        .as_ref()
        .map(|d| compare(&episodes, d, total_steps, scenario.dt));
    let out = RunReport {
        scenario: &scenario.name,
        sampler: scenario.settings.sampler.name(),
        samples: scenario.settings.samples,
        seed: scenario.settings.seed,
        start: &start.q,
        episodes: &episodes,
        summary: summarize(&episodes, deadline_ms),
        deterministic: deterministic
            .as_deref()
            .map(|d| BaselineReport::new(d, deadline_ms)),
        exact: exact
            .as_deref()
            .map(|d| BaselineReport::new(d, deadline_ms)),
        comparison,
    };
    if args.common.json {
        println!(
            "{}",
            serde_json::to_string(&out).expect("reports serialise")
        );
        return Ok(());
    }
    println!(
        "scenario  {} (sampler {}, {} rollouts per step, seed {})",
        out.scenario, out.sampler, out.samples, out.seed
    );
    println!("start     {:?}", out.start);
    print_episodes("path-integral control", &episodes, &out.summary);
    if let Some(d) = &out.deterministic {
        print_episodes(
            "deterministic control (same plant noise)",
            d.episodes,
            &d.summary,
        );
    }
    if let Some(d) = &out.exact {
        print_episodes(
            "exact optimal control (the closed form's; same plant noise)",
            d.episodes,
            &d.summary,
        );
    }
    if let Some(c) = &out.comparison {
        println!("mean |u| over the first half of each episode:");
        println!(
            "  path-integral  {:.4} (std error {:.4})",
            c.stochastic_mean_abs_control, c.stochastic_std_error
        );
        println!(
            "  deterministic  {:.4} (std error {:.4})",
            c.deterministic_mean_abs_control, c.deterministic_std_error
        );
        println!(
            "  difference     {:.4} (std error {:.4}, paired)",
            c.difference, c.difference_std_error
        );
    }
    Ok(())
}

/// Where and what to record, checked before any episode runs.
#[cfg(feature = "rerun")]
struct Recording {
    settings: pathint::record::RecordSettings,
    episode: RecordEpisode,
}
#[cfg(not(feature = "rerun"))]
enum Recording {}

fn recording(args: &RecordArgs, episodes: usize) -> Result<Option<Recording>> {
    if args.record.is_none() && !args.spawn && args.connect.is_none() {
        return Ok(None);
    }
    if let RecordEpisode::Index(e) = args.record_episode
        && e >= episodes
    {
        return Err(Error::Input(format!(
            "--record-episode {e} is not among the {episodes} episode(s) run"
        )));
    }
    if let Some(path) = &args.record
        && path.extension().and_then(|e| e.to_str()) != Some("rrd")
    {
        return Err(Error::Input(format!(
            "--record {}: a Rerun recording file must end in .rrd",
            path.display()
        )));
    }
    #[cfg(feature = "rerun")]
    {
        use pathint::record::{RecordSettings, Sink};
        let sink = match (&args.record, &args.connect) {
            (Some(path), _) => Sink::File(path.clone()),
            (None, Some(addr)) => Sink::Connect(addr.clone()),
            (None, None) => Sink::Spawn,
        };
        Ok(Some(Recording {
            settings: RecordSettings {
                sink,
                max_rollouts: args.record_rollouts,
                seed: 0,
            },
            episode: args.record_episode,
        }))
    }
    #[cfg(not(feature = "rerun"))]
    Err(Error::Input(
        "this pathint was built without the `rerun` feature: --record, --spawn and --connect \
         are not available"
            .into(),
    ))
}

#[cfg(feature = "rerun")]
fn recorder<P: Plant>(
    scenario: &Scenario,
    controller: &Controller<P>,
    recording: &Recording,
    episode: usize,
) -> Result<pathint::record::Recorder> {
    use pathint::record::{RecordSettings, Recorder, Scene};
    let problem = controller.problem();
    let scene = Scene {
        name: scenario.name.clone(),
        hazards: problem.costs.hazards.clone(),
        probes: problem.plant.probes().to_vec(),
        visuals: problem.plant.visuals()?,
        channels: problem.plant.channels().to_vec(),
        dt: problem.dt,
    };
    let settings = RecordSettings {
        seed: controller.settings().seed,
        ..recording.settings.clone()
    };
    Recorder::new(scene, settings, episode as u64)
}

fn run_episodes(
    scenario: &Scenario,
    start: &PlantState,
    count: usize,
    baseline: Option<&str>,
    recording: Option<&Recording>,
) -> Result<Vec<EpisodeReport>> {
    scenario.with_problem(Episodes {
        start,
        count,
        baseline,
        recording,
    })
}

/// `count` closed-loop episodes from `start` (with a baseline controller, and recorded).
struct Episodes<'a> {
    start: &'a PlantState,
    count: usize,
    baseline: Option<&'a str>,
    recording: Option<&'a Recording>,
}

impl ProblemTask for Episodes<'_> {
    type Output = Vec<EpisodeReport>;

    fn run<P: Plant>(self, scenario: &Scenario, problem: Problem<P>) -> Result<Self::Output> {
        episodes_with(
            scenario,
            problem,
            self.start,
            self.count,
            self.baseline,
            self.recording,
        )
    }
}

fn episodes_with<P: Plant>(
    scenario: &Scenario,
    problem: Problem<P>,
    start: &PlantState,
    count: usize,
    baseline: Option<&str>,
    recording: Option<&Recording>,
) -> Result<Vec<EpisodeReport>> {
    let mut settings = scenario.settings.clone();
    settings.keep_paths |= recording.is_some();
    let mut controller = match baseline {
        Some("exact") => {
            let slit = SlitProblem::of(scenario)
                .ok_or_else(|| Error::Input("the scenario has no closed form".into()))?;
            Controller::with_sampler(problem, settings, Box::new(ExactSlit::new(slit)))?
        }
        Some(_) => {
            settings.sampler = SamplerKind::Deterministic;
            Controller::new(problem, settings)?
        }
        None => Controller::new(problem, settings)?,
    };
    let label = match baseline {
        Some("exact") => "exact-control episode",
        Some(_) => "deterministic episode",
        None => "episode",
    };
    let steps = controller.problem().total_steps();
    let line = progress(format!("{label} 1/{count}"));
    let mut episodes = Vec::with_capacity(count);
    for e in 0..count {
        #[cfg(feature = "rerun")]
        let mut recorder = match recording {
            Some(r) if r.episode == RecordEpisode::Index(e) => {
                Some(recorder(scenario, &controller, r, e)?)
            }
            _ => None,
        };
        #[cfg(feature = "rerun")]
        let inner = recorder.as_mut().map(|r| r as &mut dyn EpisodeObserver);
        #[cfg(not(feature = "rerun"))]
        let inner: Option<&mut dyn EpisodeObserver> = recording.map(|r| match *r {});
        let mut shown = EpisodeProgress {
            label,
            episode: e,
            count,
            steps,
            line: &line,
            inner,
        };
        episodes.push(run_episode(
            &mut controller,
            start,
            e as u64,
            Some(&mut shown),
        )?);
    }
    // The first survivor, run again with the recorder: an episode's noise is its own
    // streams', so the second run is the first (under `--realtime` only nearly: its steps'
    // draws depend on the wall clock).
    #[cfg(feature = "rerun")]
    if let Some(r) = recording.filter(|r| r.episode == RecordEpisode::FirstSurvivor) {
        let e = episodes.iter().position(|e| e.survived).unwrap_or(0);
        let mut recorder = recorder(scenario, &controller, r, e)?;
        run_episode(&mut controller, start, e as u64, Some(&mut recorder))?;
        let which = if episodes[e].survived {
            "the first that survived"
        } else {
            "none survived"
        };
        eprintln!("recorded episode {e} ({which})");
    }
    Ok(episodes)
}

/// Which episode and step a run is at, for the progress line (a control step with the
/// Laplace sampler on an arm takes seconds); every step is passed on to the recorder, if one
/// watches the episode.
struct EpisodeProgress<'a> {
    label: &'a str,
    episode: usize,
    count: usize,
    steps: usize,
    line: &'a Progress,
    inner: Option<&'a mut dyn EpisodeObserver>,
}

impl EpisodeObserver for EpisodeProgress<'_> {
    fn step(&mut self, view: &StepView) -> Result<()> {
        self.line.set(format!(
            "{} {}/{}, step {}/{}",
            self.label,
            self.episode + 1,
            self.count,
            view.step + 1,
            self.steps
        ));
        match self.inner.as_deref_mut() {
            Some(o) => o.step(view),
            None => Ok(()),
        }
    }

    fn finish(&mut self, end: &EpisodeEnd, report: &EpisodeReport) -> Result<()> {
        match self.inner.as_deref_mut() {
            Some(o) => o.finish(end, report),
            None => Ok(()),
        }
    }
}

/// One line `NAME (UNIT, end of each episode): v0 v1 ..` when some episode has the value
/// (`-` where one has not).
fn print_per_episode(
    name: &str,
    unit: &str,
    episodes: &[EpisodeReport],
    value: impl Fn(&EpisodeReport) -> Option<f64>,
) {
    if episodes.iter().all(|e| value(e).is_none()) {
        return;
    }
    let values: Vec<String> = episodes
        .iter()
        .map(|e| value(e).map_or("-".into(), |v| Readable(v, 4).to_string()))
        .collect();
    println!("{name} ({unit}): {}", values.join(" "));
}

fn print_episodes(title: &str, episodes: &[EpisodeReport], s: &RunSummary) {
    println!("{title}:");
    println!(
        "{:>7} {:>8} {:>10} {:>10} {:>10} {:>6} {:>6} {:>9} {:>8}",
        "episode", "survived", "cost", "control", "terminal", "steps", "dead", "step ms", "ESS"
    );
    for (i, e) in episodes.iter().enumerate() {
        println!(
            "{:>7} {:>8} {:>10} {:>10} {:>10} {:>6} {:>6} {:>9.3} {:>8.1}",
            i,
            e.survived,
            Readable(e.cost, 4),
            Readable(e.control_cost, 4),
            Readable(e.terminal_cost, 4),
            e.steps,
            e.dead_steps,
            e.step_times.median_step_ms,
            e.median_ess
        );
    }
    print_per_episode("reach error", "m, end of each episode", episodes, |e| {
        e.reach_error
    });
    print_per_episode(
        "orientation error",
        "rad, end of each episode",
        episodes,
        |e| e.orientation_error,
    );
    print_per_episode(
        "peak speed",
        "fraction of the URDF velocity limit, each episode",
        episodes,
        |e| e.peak_speed_fraction,
    );
    print_per_episode(
        "peak effort",
        "fraction of the URDF effort limit, each episode",
        episodes,
        |e| e.peak_effort_fraction,
    );
    for (i, e) in episodes.iter().enumerate() {
        if let Some(d) = &e.death {
            println!("episode {i} died: {d}");
        }
    }
    println!("survival_fraction    {:.4}", s.survival_fraction);
    println!(
        "mean_cost_survivors  {} (std error {})",
        Readable(s.mean_cost_survivors, 4),
        Readable(s.std_error_cost, 4)
    );
    let t = &s.step_times;
    println!(
        "step_ms              median {:.3}, p90 {:.3}, p99 {:.3}, max {:.3}",
        t.median_step_ms, t.p90_step_ms, t.p99_step_ms, t.max_step_ms
    );
    println!(
        "deadline_misses      {} of {} steps over {:.3} ms",
        t.deadline_misses, s.steps, s.deadline_ms
    );
    if s.warmup_ms >= 0.1 {
        println!(
            "warmup_ms            {:.1} (the longest pre-start plan)",
            s.warmup_ms
        );
    }
    if s.late_controls > 0 {
        println!(
            "late_controls        {} (the plant held the previous control for {} steps)",
            s.late_controls, s.held_steps
        );
    }
    if let Some(jerk) = s.mean_squared_jerk {
        println!(
            "mean_squared_jerk    {} (per step and coordinate, (d3q/dt3)^2; mean over episodes)",
            Readable(jerk, 4)
        );
    }
    if s.mean_draws > 0.0 {
        println!(
            "median_ess           {:.1} (median {:.1}% of the rollouts a step weighs; {:.2} draws per step)",
            s.median_ess,
            100.0 * s.median_ess_fraction,
            s.mean_draws
        );
    }
    if s.unreliable_steps > 0 && s.mean_draws > 0.0 {
        println!(
            "unreliable_steps     {} (control steps with ESS below 10: their error bars mean little)",
            s.unreliable_steps
        );
    }
    if s.diverged_rollouts > 0 {
        println!(
            "diverged_rollouts    {} (state or cost stopped being finite; counted as dead)",
            s.diverged_rollouts
        );
    }
    println!(
        "fallback_steps       {} (control steps where every rollout of the proposal died; redrawn from the uncontrolled diffusion)",
        s.fallback_steps
    );
    println!(
        "dead_steps           {} (control steps where every rollout died; the warm start was applied)",
        s.dead_steps
    );
}

/// `points` evenly spaced values from `from` to `to`, checked along with the sample count.
fn grid(from: f64, to: f64, points: usize, samples: usize) -> Result<Vec<f64>> {
    if samples == 0 || points < 2 || !from.is_finite() || !to.is_finite() || from >= to {
        return Err(Error::Input(
            "need --samples >= 1, --points >= 2 and --from < --to".into(),
        ));
    }
    Ok((0..points)
        .map(|i| from + (to - from) * i as f64 / (points - 1) as f64)
        .collect())
}

fn figure_slit(args: &SlitArgs) -> Result<()> {
    let xs = grid(args.from, args.to, args.points, args.samples)?;
    pathint::figure::plot::check_path(&args.out)?;
    let scenario = load_with_seed(&args.scenario, args.seed)?;
    let line = progress(format!("start position 1/{}", xs.len()));
    let rows = pathint::figure::slit::table(&scenario, args.samples, &xs, &mut |done, total| {
        line.set(format!("start position {}/{total}", (done + 1).min(total)))
    })?;
    drop(line);
    let panel = pathint::figure::slit::panel(&scenario, args.samples, &rows);
    pathint::figure::plot::draw(&args.out, &[panel], 1)?;
    if let Some(table) = &args.table {
        pathint::figure::write_table(table, &rows)?;
    }
    let errors: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.exact.map(|e| (r.laplace_mc - e).abs()))
        .collect();
    println!("wrote {}", args.out.display());
    if !errors.is_empty() {
        let max = errors.iter().cloned().fold(0.0, f64::max);
        let shift: Vec<f64> = rows
            .iter()
            .filter_map(|r| r.exact.map(|e| r.laplace - e))
            .collect();
        let (lo, hi) = shift
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
                (a.min(*s), b.max(*s))
            });
        let dead = rows.iter().filter(|r| !r.naive_mc.is_finite()).count();
        println!(
            "max |J_laplace_mc - J_exact| = {max:.4} over {} points (N = {})",
            errors.len(),
            args.samples
        );
        println!("J_laplace - J_exact from {lo:.4} to {hi:.4}");
        println!(
            "naive MC: every rollout died at {dead} of {} points",
            rows.len()
        );
    }
    Ok(())
}

fn sweep(args: &SweepArgs) -> Result<()> {
    if args.values.is_empty() || args.values.iter().any(|v| !v.is_finite()) {
        return Err(Error::Input("--values needs finite numbers".into()));
    }
    if args.samples == Some(0) {
        return Err(Error::Input("--samples must be at least 1".into()));
    }
    let source = std::fs::read_to_string(&args.scenario).map_err(|source| Error::Io {
        path: args.scenario.clone(),
        source,
    })?;
    let line = progress(format!("{} value 1/{}", args.param, args.values.len()));
    let report = pathint::sweep::sweep(
        &source,
        &args.scenario,
        &args.param,
        &args.values,
        &args.states,
        args.time,
        args.samples,
        args.seed,
        &mut |done, total| {
            line.set(format!(
                "{} value {}/{total}",
                args.param,
                (done + 1).min(total)
            ))
        },
    )?;
    drop(line);
    if let Some(table) = &args.table {
        pathint::figure::write_table(table, &report.rows)?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).expect("sweeps serialise")
        );
        return Ok(());
    }
    println!(
        "{:>10} {:>8} {:>10} {:>10} {:>10} {:>9} {:>7}",
        args.param, "x", "J", "u", "u se", "ess", "alive"
    );
    for r in &report.rows {
        println!(
            "{:>10} {:>8} {:>10.4} {:>10.4} {:>10.4} {:>9.1} {:>7.4}",
            r.value, r.x, r.cost_to_go, r.control, r.control_std_error, r.ess, r.alive_fraction
        );
    }
    println!(
        "slope du/dx at x = 0 (from x = +-{}):",
        pathint::sweep::SLOPE_STEP
    );
    for s in &report.slopes {
        let nu_t = s
            .nu_t
            .map(|v| format!("  nu T = {v:.3}"))
            .unwrap_or_default();
        let theory = s
            .theory
            .map(|v| format!("  theory {v:.4}"))
            .unwrap_or_default();
        println!(
            "  {} = {}: {:.4} +- {:.4}{nu_t}{theory}",
            args.param, s.value, s.slope, s.std_error
        );
    }
    match (report.sign_change, report.sign_change_nu_t) {
        (Some(v), Some(nt)) => println!(
            "the slope changes sign at {} = {v:.4} (nu T = {nt:.4}; theory: nu T = 1)",
            args.param
        ),
        (Some(v), None) => println!("the slope changes sign at {} = {v:.4}", args.param),
        _ => println!("the slope does not change sign over these values"),
    }
    Ok(())
}

fn load_with_seed(path: &PathBuf, seed: Option<u64>) -> Result<Scenario> {
    let mut scenario = Scenario::load(path)?;
    if let Some(seed) = seed {
        scenario.settings.seed = seed;
    }
    Ok(scenario)
}

fn figure_delayed_choice(args: &DelayedChoiceArgs) -> Result<()> {
    if args.episodes == 0 || args.samples == 0 {
        return Err(Error::Input(
            "need --episodes >= 1 and --samples >= 1".into(),
        ));
    }
    pathint::figure::plot::check_path(&args.out)?;
    let scenario = load_with_seed(&args.scenario, args.seed)?;
    let line = progress(format!("{} paired episodes", args.episodes));
    let (stochastic, deterministic) =
        pathint::figure::delayed_choice::paired_episodes(&scenario, args.episodes, args.samples)?;
    drop(line);
    let panels =
        pathint::figure::delayed_choice::trajectory_panels(&scenario, &stochastic, &deterministic);
    pathint::figure::plot::draw(&args.out, &panels, 2)?;
    println!("wrote {}", args.out.display());
    Ok(())
}

fn figure_symmetry(args: &SymmetryArgs) -> Result<()> {
    let xs = grid(args.from, args.to, args.points, args.samples)?;
    pathint::figure::plot::check_path(&args.out)?;
    let scenario = load_with_seed(&args.scenario, args.seed)?;
    let line = progress(format!(
        "{} times x {} states x {} rollouts",
        args.times.len(),
        xs.len(),
        args.samples
    ));
    let panel =
        pathint::figure::delayed_choice::symmetry_panel(&scenario, &args.times, &xs, args.samples)?;
    drop(line);
    pathint::figure::plot::draw(&args.out, &[panel], 1)?;
    println!("wrote {}", args.out.display());
    Ok(())
}

fn inspect(args: &InspectArgs) -> Result<()> {
    let packages = pathint::urdf::PackagePaths::with_environment(args.package_paths.clone());
    let report = pathint::urdf::inspect::inspect(
        &args.urdf,
        &packages,
        &args.q,
        args.link.as_deref(),
        args.hull_vertices.0,
    )?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).expect("reports serialise")
        );
        return Ok(());
    }
    println!(
        "robot   {} ({} dof, mass {:.4} kg)",
        report.robot, report.dof, report.mass
    );
    println!("links   {}", report.links.join(", "));
    println!(
        "{:<22} {:<10} {:<22} {:>10} {:>10} {:<8} {:<18} child",
        "joint", "type", "axis", "lower", "upper", "actuated", "parent"
    );
    let limit = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    for j in &report.joints {
        let axis = format!("{:.3} {:.3} {:.3}", j.axis[0], j.axis[1], j.axis[2]);
        let actuated = match &j.mimic {
            Some(m) => format!("mimics {m}"),
            None => j.actuated.to_string(),
        };
        println!(
            "{:<22} {:<10} {:<22} {:>10} {:>10} {:<8} {:<18} {}",
            j.name,
            j.kind,
            axis,
            limit(j.lower),
            limit(j.upper),
            actuated,
            j.parent,
            j.child
        );
    }
    let q: Vec<String> = report.q.iter().map(|(n, v)| format!("{n}={v}")).collect();
    println!("q       {}", q.join(","));
    let [x, y, z] = report.position;
    let [qx, qy, qz, qw] = report.rotation;
    println!("link    {}", report.link);
    println!("position [{x:.6}, {y:.6}, {z:.6}] m");
    println!("rotation [{qx:.6}, {qy:.6}, {qz:.6}, {qw:.6}] (x, y, z, w)");
    for h in &report.hulls {
        println!(
            "hull    {}: {} of {} vertices, reaching at most {:.1} mm beyond the mesh's hull",
            h.link,
            h.cost.vertices,
            h.cost.original_vertices,
            1e3 * h.cost.error
        );
    }
    Ok(())
}
