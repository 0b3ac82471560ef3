//! `estimate` and `run`: one estimate, and closed-loop episodes with their baselines and recording.

use super::*;
use crate::study::{RunItem, RunStudy, partial_writer, print_run, wrote_shard};

pub(crate) fn estimate(args: &EstimateArgs) -> Result<()> {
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
        rollout_steps: outcome.rollout_steps,
    };
    if args.common.json {
        print_json(&out);
        return Ok(());
    }
    print!("{out}");
    Ok(())
}

pub(crate) fn run(args: &RunArgs) -> Result<()> {
    if args.episodes == 0 {
        return Err(Error::Input("--episodes must be at least 1".into()));
    }
    let mut scenario = scenario(&args.common)?;
    scenario.settings.realtime = args.realtime;
    let start = scenario.start_state(args.common.start);
    let recording = recording(&args.record, args.episodes)?;
    let baseline = args.compare;
    if baseline == Some(Baseline::Exact) && SlitProblem::of(&scenario).is_none() {
        return Err(Error::Input(format!(
            "--compare exact: {} has no closed form (a first-order point mass at constant \
             forward speed, one actuated axis, at most one thin wall of boxes, no running cost)",
            scenario.name
        )));
    }
    let sharded = args.shard.get();
    if sharded.is_some() && args.realtime {
        return Err(Error::Input(
            "--shard with --realtime: a real-time run's episodes depend on the wall clock, so \
             its shards would not merge into one study exactly"
                .into(),
        ));
    }
    if sharded.is_some() && args.common.json {
        return Err(Error::Input(
            "--json is for the whole study: give it to `pathint merge`".into(),
        ));
    }
    if sharded.is_some() && recording.is_some() {
        return Err(Error::Input(
            "--shard with a recording: record the episode in a run of its own (an episode's \
             noise is its own, so `run --episodes N --record-episode K` shows the sharded \
             study's episode K)"
                .into(),
        ));
    }
    let study = RunStudy {
        scenario: scenario.name.clone(),
        sampler: scenario.settings.sampler.name().to_string(),
        samples: scenario.settings.samples,
        seed: scenario.settings.seed,
        start: start.q.clone(),
        episodes: args.episodes,
        compare: baseline.map(|b| b.name().to_string()),
        package_paths: args.common.package_paths.clone(),
        total_steps: (scenario.duration / scenario.dt).round() as usize,
        dt: scenario.dt,
        deadline_ms: scenario.settings.deadline_ms(scenario.dt),
        plant_noise: scenario.noise.plant_share(),
        set: args.common.set.clone(),
    };
    let shard = sharded.map_or(Shard::WHOLE, |(s, _)| s);
    let share = shard.share(args.episodes);
    let writer = sharded
        .map(|(s, out)| {
            partial_writer(
                "run",
                &args.common.scenario,
                &scenario.inputs,
                &study,
                s,
                out,
                args.episodes,
            )
        })
        .transpose()?;
    let episodes = run_episodes(
        &scenario,
        &start,
        share.clone(),
        args.episodes,
        None,
        recording.as_ref(),
    )?;
    let baselines = baseline
        .map(|b| {
            run_episodes(
                &scenario,
                &start,
                share.clone(),
                args.episodes,
                Some(b),
                None,
            )
        })
        .transpose()?;
    let (Some(mut writer), Some((shard, out))) = (writer, sharded) else {
        print_run(&study, &episodes, baselines.as_deref(), args.common.json);
        return Ok(());
    };
    let mut baselines = baselines.map(|b| b.into_iter());
    for (i, episode) in share.clone().zip(episodes) {
        let item = RunItem {
            episode: episode.into(),
            baseline: baselines.as_mut().and_then(|b| b.next()).map(Into::into),
        };
        writer.item(i, &item)?;
    }
    writer.finish()?;
    wrote_shard(shard, out, "episodes", share);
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
    start: &PlantState,
    recording: &Recording,
    episode: usize,
) -> Result<pathint::record::Recorder> {
    use pathint::record::{RecordSettings, Recorder, Scene};
    let scene = Scene::of(controller.problem(), &scenario.name, start)?;
    let settings = RecordSettings {
        seed: controller.settings().seed,
        ..recording.settings.clone()
    };
    Recorder::new(scene, settings, episode as u64)
}

fn run_episodes(
    scenario: &Scenario,
    start: &PlantState,
    indices: std::ops::Range<usize>,
    count: usize,
    baseline: Option<Baseline>,
    recording: Option<&Recording>,
) -> Result<Vec<EpisodeReport>> {
    scenario.with_problem(Episodes {
        start,
        indices,
        count,
        baseline,
        recording,
    })
}

/// Episodes `indices` of `count` closed-loop episodes from `start` (with a baseline
/// controller, and recorded). Each episode's streams are its index's, whichever others run.
struct Episodes<'a> {
    start: &'a PlantState,
    indices: std::ops::Range<usize>,
    count: usize,
    baseline: Option<Baseline>,
    recording: Option<&'a Recording>,
}

impl ProblemTask for Episodes<'_> {
    type Output = Vec<EpisodeReport>;

    fn run<P: Plant>(self, scenario: &Scenario, problem: Problem<P>) -> Result<Self::Output> {
        episodes_with(
            scenario,
            problem,
            self.start,
            self.indices,
            self.count,
            self.baseline,
            self.recording,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn episodes_with<P: Plant>(
    scenario: &Scenario,
    problem: Problem<P>,
    start: &PlantState,
    indices: std::ops::Range<usize>,
    count: usize,
    baseline: Option<Baseline>,
    recording: Option<&Recording>,
) -> Result<Vec<EpisodeReport>> {
    let mut settings = scenario.settings.clone();
    settings.keep_paths |= recording.is_some();
    let mut controller = match baseline {
        Some(Baseline::Exact) => {
            let slit = SlitProblem::of(scenario)
                .ok_or_else(|| Error::Input("the scenario has no closed form".into()))?;
            Controller::with_sampler(problem, settings, Box::new(ExactSlit::new(slit)))?
        }
        Some(Baseline::Deterministic) => {
            settings.sampler = SamplerKind::Deterministic;
            Controller::new(problem, settings)?
        }
        None => Controller::new(problem, settings)?,
    };
    let label = match baseline {
        Some(Baseline::Exact) => "exact-control episode",
        Some(Baseline::Deterministic) => "deterministic episode",
        None => "episode",
    };
    let steps = controller.problem().total_steps();
    let line = progress(format!("{label} {}/{count}", indices.start + 1));
    let mut episodes = Vec::with_capacity(indices.len());
    let seed = controller.settings().seed;
    for e in indices {
        let start = &scenario.episode_start(start, seed, e as u64)?;
        #[cfg(feature = "rerun")]
        let mut recorder = match recording {
            Some(r) if r.episode == RecordEpisode::Index(e) => {
                Some(recorder(scenario, &controller, start, r, e)?)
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
        let mut report = run_episode(&mut controller, start, e as u64, Some(&mut shown))?;
        if !scenario.start_draw.is_fixed() {
            report.start = Some(start.q.clone());
        }
        episodes.push(report);
    }
    // The first survivor, run again with the recorder: an episode's noise is its own
    // streams', so the second run is the first (under `--realtime` only nearly: its steps'
    // draws depend on the wall clock).
    #[cfg(feature = "rerun")]
    if let Some(r) = recording.filter(|r| r.episode == RecordEpisode::FirstSurvivor) {
        let e = episodes.iter().position(|e| e.survived).unwrap_or(0);
        let start = &scenario.episode_start(start, seed, e as u64)?;
        let mut recorder = recorder(scenario, &controller, start, r, e)?;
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
