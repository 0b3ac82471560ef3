//! The `pathint` command line: parse, call the library, print.

use clap::{Args, Parser, Subcommand};
use pathint::controller::Controller;
use pathint::episode::{EpisodeEnd, EpisodeObserver, EpisodeReport, StepView, run_episode};
use pathint::error::{Error, Result};
use pathint::exact::SlitProblem;
use pathint::plant::{Plant, PlantState};
use pathint::problem::Problem;
use pathint::progress::Progress;
use pathint::sampler::{ExactSlit, SamplerKind};
use pathint::scenario::{ProblemTask, Scenario};
use pathint::shard::Shard;
use pathint::summary::{
    BaselineReport, EstimateReport, ModesReport, RunReport, compare, summarize,
};
use std::path::PathBuf;
use std::process::ExitCode;

mod args;
mod figures;
mod inspect;
mod run;
mod study;

use args::*;
use figures::{figure_delayed_choice, figure_slit, figure_symmetry, sweep};
use inspect::inspect;
use run::{estimate, run};
use study::merge;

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
    /// Make a sharded study's output (`run`, `sweep`, `figure slit` or `figure symmetry` with `--shard K/N
    /// --out FILE`) of its shards' partial results, exactly as the unsharded command would
    /// (wall-clock timings aside), after checking they are every shard of one study.
    Merge(MergeArgs),
    /// List a URDF's links and joints, its mass, and the world pose of one link at given joint
    /// values, as read back from the Rapier multibody.
    Inspect(InspectArgs),
}

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so printing to a closed pipe panics; the default disposition ends
    // the process quietly, as `head` expects of the commands before it.
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread starts; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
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
        Command::Merge(a) => merge(&a),
    }
}

/// A report as one JSON object on stdout (`--json`).
fn print_json(report: &impl serde::Serialize) {
    println!(
        "{}",
        serde_json::to_string(report).expect("reports serialise")
    );
}

/// The most worker threads a command starts.
const MAX_THREADS: usize = 1024;

fn with_threads(threads: Option<usize>, job: impl FnOnce() -> Result<()> + Send) -> Result<()> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if n == 0 {
            return Err(Error::Input("--threads must be at least 1".into()));
        }
        // Each thread is an OS thread with its own stack: a typo such as 100000 would exhaust
        // memory before any work began.
        if n > MAX_THREADS {
            return Err(Error::Input(format!(
                "--threads {n}: at most {MAX_THREADS} (this machine has {} cores)",
                std::thread::available_parallelism().map_or(1, |c| c.get())
            )));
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
    let mut scenario =
        Scenario::load_overridden(&common.scenario, &common.package_paths, &common.set)?;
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
    if common.start.is_some() {
        scenario.pin_start();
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
