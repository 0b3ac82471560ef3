//! Rerun recordings of closed-loop episodes.
//!
//! A [`Recorder`] is an [`EpisodeObserver`]: after every control step it logs the step's
//! sampled rollouts (coloured by normalised weight, killed ones in red and cut where they
//! died), the Laplace modes, the executed path, the plant posed from its Rapier world, and the
//! step's scalars; once, the obstacles, the target, and the first step's rollouts. Everything
//! is on two timelines, `step` (the control step) and `sim_time` (seconds). The layout (a 3-D
//! view beside one plot per scalar, framed on the action, a planar problem seen straight down)
//! is sent as a blueprint.
//!
//! Logging happens on the control thread but only copies points into Arrow arrays: the Rerun
//! SDK batches, encodes and writes on its own threads.

use crate::cost::{Hazards, Region};
use crate::episode::{EpisodeEnd, EpisodeObserver, EpisodeReport, StepView};
use crate::error::{Error, Result};
use crate::plant::{Plant, PlantState, RolloutBatch};
use crate::problem::Problem;
use crate::rng::{Purpose, StreamKey};
use crate::rollout::Rollout;
use crate::urdf::visual::Visual;
use parry3d::math::Pose;
use parry3d::shape::{Shape, SharedShape};
use rand::seq::index::sample;
use rerun::{RecordingStream, RecordingStreamBuilder};
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

pub mod view;

/// Where a recording goes.
#[derive(Clone, Debug)]
pub enum Sink {
    /// An `.rrd` file.
    File(PathBuf),
    /// A Rerun viewer started from `rerun` on the `PATH` (or the one already listening).
    Spawn,
    /// A running viewer or server: `HOST:PORT` or a full `rerun+http://HOST:PORT/proxy` URL.
    Connect(String),
}

/// Rollouts drawn per step unless the settings say otherwise (`run --record-rollouts`).
pub const DEFAULT_MAX_ROLLOUTS: usize = 100;

/// How much a recording holds.
#[derive(Clone, Debug)]
pub struct RecordSettings {
    /// Where it goes.
    pub sink: Sink,
    /// At most this many rollouts drawn per step: the heaviest half, then a uniform random
    /// sample of the rest (killed ones included). The estimate always uses all of them.
    pub max_rollouts: usize,
    /// Seed of the random choice of drawn rollouts (it never touches the control's streams).
    pub seed: u64,
}

/// What is static about the task: drawn once.
pub struct Scene {
    /// Recording name shown in the viewer (the scenario's name).
    pub name: String,
    /// Killing sets and potentials.
    pub hazards: Hazards,
    /// The plant's probe shapes, drawn at their poses every step as `world/plant`.
    pub probes: Vec<SharedShape>,
    /// What is drawn of the plant's links (an arm's URDF visuals), posed every step; with
    /// visuals the probes are drawn as wireframes.
    pub visuals: Vec<Visual>,
    /// Names of the control channels (`control/<name>`).
    pub channels: Vec<String>,
    /// Control time step, seconds.
    pub dt: f64,
    /// Where the end cost is least, per world axis: pinned to a value, or free (`None`); drawn
    /// as a point, line or plane. `None` when the end cost is not on world positions (an
    /// arm's joint targets).
    pub target: Option<[Option<f64>; 3]>,
    /// The plant's velocity along the world axes it moves along free of noise (a slit
    /// problem's time axis), or `None` per axis: where the horizon ends along them is drawn,
    /// and a planar picture stretches them to readable proportions.
    pub drift: [Option<f64>; 3],
    /// The probes' start position along each drifting axis plus the horizon's travel.
    pub end: [Option<f64>; 3],
    /// The links that are free bodies the plant pushes: their paths are drawn.
    pub free_bodies: Vec<usize>,
}

impl Scene {
    /// The scene of a problem's episodes from `start` at time 0, named `name`.
    pub fn of<P: Plant>(problem: &Problem<P>, name: &str, start: &PlantState) -> Result<Self> {
        let plant = &problem.plant;
        let at = plant.probe_poses_at(start);
        let origin = at
            .first()
            .map_or([0.0; 3], |p| p.translation.to_array().map(f64::from));
        let drift = plant
            .noise_free_motion(start)
            .map(|v| v.filter(|v| v.abs() > 1e-12));
        let end = [0, 1, 2].map(|i| drift[i].map(|v| origin[i] + v * problem.final_time));
        let costs = &problem.costs;
        let target = if let Some(reach) = &costs.reach {
            Some(reach.target.map(Some))
        } else if let Some(goal) = &costs.object_goal {
            // At the object's height: the goal of its centre.
            let height = plant.objects().iter().find(|o| o.name == goal.object);
            Some([
                Some(goal.target[0]),
                Some(goal.target[1]),
                height.map(|o| o.height),
            ])
        } else if let Some(c) = &costs.terminal {
            let axes: Option<Vec<usize>> = c.indices.iter().map(|&i| plant.world_axis(i)).collect();
            axes.map(|axes| {
                let mut pinned = end;
                for (axis, t) in axes.into_iter().zip(&c.target) {
                    pinned[axis] = Some(*t);
                }
                pinned
            })
        } else {
            None
        };
        Ok(Self {
            name: name.to_string(),
            hazards: costs.hazards.clone(),
            probes: plant.probes().to_vec(),
            visuals: plant.visuals()?,
            free_bodies: plant.free_bodies(),
            channels: plant.channels().to_vec(),
            dt: problem.dt,
            target,
            drift,
            end,
        })
    }
}

/// Entity paths, in one place so that the layout, docs/recordings.md and the test agree.
pub mod entity {
    /// Killing sets, static (children `boxes`, `balls`, `capsules`, `other`).
    pub const OBSTACLES: &str = "world/obstacles";
    /// Finite potentials, static.
    pub const POTENTIALS: &str = "world/potentials";
    /// Each step's drawn rollouts.
    pub const ROLLOUTS: &str = "world/rollouts";
    /// The first step's drawn rollouts, faded and static: the sampled diffusion from the
    /// start (the paper's Fig. 1) stays in the picture at every step.
    pub const FIRST_ROLLOUTS: &str = "world/first_rollouts";
    /// Where each step's drawn killed rollouts died.
    pub const DEATHS: &str = "world/deaths";
    /// Each step's Laplace modes (when the sampler finds them).
    pub const LAPLACE: &str = "world/laplace";
    /// The executed path up to the step.
    pub const TRAJECTORY: &str = "world/trajectory";
    /// Where the episode's plant died (only in an episode that did).
    pub const EPISODE_DEATH: &str = "world/trajectory/death";
    /// The path of each free body the plant pushes, `world/objects/<i>` (see
    /// [`crate::plant::Plant::free_bodies`]).
    pub const OBJECT_PATHS: &str = "world/objects";
    /// The pushed bodies' paths along each step's drawn rollouts (coloured as the rollouts).
    pub const OBJECT_ROLLOUTS: &str = "world/rollouts/objects";
    /// The same along the first step's rollouts, faded and static.
    pub const FIRST_OBJECT_ROLLOUTS: &str = "world/first_rollouts/objects";
    /// Where the end cost is least (a reach target, a slit problem's target point), static.
    pub const TARGET: &str = "world/target";
    /// Where the horizon ends along the axes the plant drifts along free of noise, static.
    pub const HORIZON_END: &str = "world/horizon_end";
    /// The plant: each collision probe `probe_<i>` and each link visual `visual_<i>` posed
    /// every step from the simulation.
    pub const PLANT: &str = "world/plant";
    /// `J = -lambda log psi` at each step's state (a gap where every rollout died).
    pub const COST_TO_GO: &str = "metrics/cost_to_go";
    /// Effective sample size of the step's weights (of every draw the estimate pools).
    pub const ESS: &str = "metrics/ess";
    /// Effective sample size of the step's last draw alone (plotted with [`ESS`]: a step
    /// that pools several draws can exceed the samples of one).
    pub const ESS_LAST_DRAW: &str = "metrics/ess/last_draw";
    /// Shape of the tail of the step's weights ([`crate::pareto::pareto_k`]; above 0.7 the
    /// step is unreliable; a gap where fewer than five rollouts survived).
    pub const PARETO_K: &str = "metrics/pareto_k";
    /// Fraction of the step's rollouts that survived.
    pub const ALIVE_FRACTION: &str = "metrics/alive_fraction";
    /// Cost accumulated by the episode so far.
    pub const COST: &str = "metrics/cost";
    /// Prefix of the executed control of each channel.
    pub const CONTROL: &str = "control";
}

/// Killed rollouts: one colour outside the weight map.
const KILLED: [u8; 4] = [220, 50, 47, 170];
const DEATH: [u8; 4] = [255, 60, 40, 255];
const OBSTACLE: [u8; 4] = [120, 120, 130, 110];
const POTENTIAL: [u8; 4] = [255, 165, 0, 60];
const TRAJECTORY: [u8; 4] = [255, 255, 255, 255];
const OBJECT_PATH: [u8; 4] = [235, 150, 40, 255];
const LAPLACE: [u8; 4] = [0, 200, 255, 255];
const PLANT: [u8; 4] = [250, 250, 250, 255];
const TARGET: [u8; 4] = [80, 230, 80, 255];
const HORIZON_END: [u8; 4] = [80, 230, 80, 120];

/// How often the control thread hands its queued frames to the writer: a live viewer lags
/// by at most this much.
const SEND_INTERVAL: Duration = Duration::from_millis(250);

/// Drawn rollouts keep at most this many segments (every k-th step, the end point always):
/// the spread and the kill points stay visible at a quarter of the data of a 100-step path.
pub const MAX_SEGMENTS: usize = 25;

/// Every k-th point of a path, with k the smallest stride that leaves at most `segments`
/// segments; the first and last points are always kept (the last is where a killed rollout
/// died).
pub fn thin(path: &[[f32; 3]], segments: usize) -> Vec<[f32; 3]> {
    let n = path.len();
    if n <= segments + 1 || segments == 0 {
        return path.to_vec();
    }
    let stride = (n - 1).div_ceil(segments);
    let mut out: Vec<[f32; 3]> = path.iter().step_by(stride).copied().collect();
    if !(n - 1).is_multiple_of(stride) {
        out.push(path[n - 1]);
    }
    out
}

/// Viridis at nine stops: a perceptually uniform map from light (0) to heavy (1) weights.
const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

/// The weight colour map at `t` in `[0, 1]`.
pub fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    std::array::from_fn(|c| (a[c] as f64 + f * (b[c] as f64 - a[c] as f64)).round() as u8)
}

/// Which rollouts to draw: all when there are at most `max`, else the heaviest `max / 2`
/// (rounded up) and a uniform sample of the others. Returned in index order.
pub fn select_rollouts(rollouts: &[Rollout], max: usize, key: StreamKey) -> Vec<usize> {
    let n = rollouts.len();
    if n <= max {
        return (0..n).collect();
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        rollouts[b]
            .log_weight
            .total_cmp(&rollouts[a].log_weight)
            .then(a.cmp(&b))
    });
    let heavy = max.div_ceil(2);
    let rest = &order[heavy..];
    let mut chosen: Vec<usize> = order[..heavy].to_vec();
    let mut rng = key.rng();
    chosen.extend(
        sample(&mut rng, rest.len(), max - heavy)
            .iter()
            .map(|i| rest[i]),
    );
    chosen.sort_unstable();
    chosen
}

/// Writes one episode into a Rerun recording. The control thread only picks what to draw
/// and copies it; a writer thread of its own makes the Rerun calls.
pub struct Recorder {
    settings: RecordSettings,
    dt: f64,
    /// Each visual's link, its pose there and its bounds in its own frame (what the first
    /// step frames of the bodies).
    bodies: Vec<(usize, Pose, SharedShape)>,
    /// The scene's target, and whether the plant pushes free bodies to it.
    target: Option<[Option<f64>; 3]>,
    pushes: bool,
    /// The links that are free bodies the plant pushes.
    free_bodies: Vec<usize>,
    /// Where the plant pushes bodies on a plane: the height just above their tops, at which
    /// the rollouts are drawn (at the bodies' own height the bodies would hide them).
    overlay: Option<f32>,
    episode: u64,
    first: bool,
    /// Frames not yet handed to the writer: sent in bunches, so that the writer (and with it
    /// Rerun's own threads) wakes a few times a second rather than every control step.
    pending: Vec<Frame>,
    last_send: Instant,
    frames: Option<mpsc::Sender<Vec<Frame>>>,
    writer: Option<thread::JoinHandle<Result<()>>>,
}

/// A polyline of world positions.
type Strip = Vec<[f32; 3]>;

/// Where the plant is in one frame.
struct PlantFrame {
    probes: Vec<Pose>,
    links: Vec<Pose>,
    trace: [f32; 3],
}

/// A step's drawn rollouts.
struct DrawnRollouts {
    /// The traced point's path along each, and its colour.
    strips: Vec<Strip>,
    colors: Vec<rerun::Color>,
    /// Where the killed ones died.
    deaths: Vec<[f32; 3]>,
    /// The paths of the bodies the plant pushes along the same rollouts, each in its
    /// rollout's colour.
    bodies: Vec<Strip>,
    body_colors: Vec<rerun::Color>,
}

/// What the writer draws for one step.
struct Frame {
    /// The episode ended here with the plant dead.
    died: bool,
    step: usize,
    time: f64,
    /// Explored region of the first step (the obstacles are drawn then), and the horizontal
    /// direction from the plant's root to the rollouts' mean point (the camera faces it).
    bounds: Option<(Bounds, [f64; 2])>,
    /// The plant's probe and link poses and its trace point.
    plant: Option<PlantFrame>,
    /// Drawn rollouts.
    rollouts: Option<DrawnRollouts>,
    /// Laplace modes and their labels.
    modes: Option<(Vec<Strip>, Vec<String>)>,
    /// J, ESS, the last draw's ESS, alive fraction and the cost so far (see
    /// [`Writer::draw`]).
    metrics: Option<[f64; 6]>,
    /// The executed control, per channel.
    control: Vec<f64>,
}

impl Recorder {
    /// A recorder of the episode `episode` that `controller` runs from `start`, into `sink`,
    /// named `name`: the controller's problem drawn as its scene, at most
    /// [`DEFAULT_MAX_ROLLOUTS`] rollouts a step drawn, chosen with the controller's seed. The
    /// rollouts are drawn when the controller keeps their paths
    /// ([`crate::controller::Settings::with_paths`]); without them a warning says so.
    pub fn for_controller<P: Plant>(
        controller: &crate::controller::Controller<P>,
        name: &str,
        start: &PlantState,
        sink: Sink,
        episode: u64,
    ) -> Result<Self> {
        let settings = controller.settings();
        if !settings.keep_paths {
            eprintln!(
                "warning: the controller keeps no rollout paths (Settings::with_paths(true)): \
                 the recording draws the plant, not its rollouts"
            );
        }
        let scene = Scene::of(controller.problem(), name, start)?;
        let record = RecordSettings {
            sink,
            max_rollouts: DEFAULT_MAX_ROLLOUTS,
            seed: settings.seed,
        };
        Self::new(scene, record, episode)
    }

    /// Records control step `step` of a loop of the caller's own: the controller's `outcome`
    /// for the plant's `state` at `step` dt, with the control and running cost accumulated
    /// so far. The poses are read from a replica of `problem`'s plant in `state`.
    pub fn record_step<P: Plant>(
        &mut self,
        problem: &Problem<P>,
        step: usize,
        state: &PlantState,
        outcome: &crate::controller::StepOutcome,
        cost_so_far: f64,
    ) -> Result<()> {
        let (probes, links, trace) = posed(problem, state);
        self.step(&StepView {
            step,
            time: step as f64 * self.dt,
            state,
            probe_poses: &probes,
            link_poses: &links,
            trace,
            outcome,
            cost_so_far,
        })
    }

    /// Ends a loop of the caller's own after `steps` control steps in `state` (`died`: the
    /// plant died there), and waits until everything is written ([`Recorder::end`]).
    pub fn end_at<P: Plant>(
        &mut self,
        problem: &Problem<P>,
        state: &PlantState,
        steps: usize,
        died: bool,
    ) -> Result<()> {
        let (probes, links, trace) = posed(problem, state);
        let end = EpisodeEnd {
            state,
            probe_poses: &probes,
            link_poses: &links,
            trace,
        };
        self.end(&end, steps, died)
    }

    /// Opens the sink and sends the layout and the static entities. Episode `episode`
    /// selects the random stream of the drawn rollouts.
    pub fn new(scene: Scene, settings: RecordSettings, episode: u64) -> Result<Self> {
        // The layout and camera are sent with the first frame, which says what to frame.
        let builder = RecordingStreamBuilder::new("pathint").recording_name(scene.name.clone());
        let stream = match &settings.sink {
            Sink::File(path) => builder
                .save(path)
                .map_err(|e| Error::Recording(format!("cannot write {}: {e}", path.display())))?,
            Sink::Spawn => builder.spawn().map_err(|e| {
                Error::Recording(format!(
                    "cannot start a Rerun viewer (is `rerun` on the PATH?): {e}"
                ))
            })?,
            Sink::Connect(addr) => {
                let url = if addr.contains("://") {
                    addr.clone()
                } else {
                    format!("rerun+http://{addr}/proxy")
                };
                builder
                    .connect_grpc_opts(url.clone())
                    .map_err(|e| Error::Recording(format!("cannot connect to {url}: {e}")))?
            }
        };
        let dt = scene.dt;
        let bodies = scene
            .visuals
            .iter()
            .map(|v| (v.link, v.origin, v.shape.clone()))
            .collect();
        let target = scene.target;
        let pushes = !scene.free_bodies.is_empty();
        let free_bodies = scene.free_bodies.clone();
        let object_paths = scene.free_bodies.iter().map(|&l| (l, Vec::new())).collect();
        let mut writer = Writer {
            stream,
            control_paths: scene.channels.iter().map(|c| control_path(c)).collect(),
            scene,
            trajectory: Vec::new(),
            object_paths,
        };
        let (frames, inbox) = mpsc::channel::<Vec<Frame>>();
        let writer = thread::Builder::new()
            .name("pathint-record".into())
            .spawn(move || {
                writer.log_static()?;
                for bunch in inbox {
                    for frame in bunch {
                        writer.draw(frame)?;
                    }
                }
                writer.flush()
            })
            .map_err(|e| Error::Recording(format!("cannot start the writer thread: {e}")))?;
        Ok(Self {
            settings,
            dt,
            bodies,
            target,
            pushes,
            free_bodies,
            overlay: None,
            episode,
            first: true,
            pending: Vec::new(),
            last_send: Instant::now(),
            frames: Some(frames),
            writer: Some(writer),
        })
    }

    /// Queues a frame; hands the queue to the writer every [`SEND_INTERVAL`] (and at the end).
    fn send(&mut self, frame: Frame, last: bool) -> Result<()> {
        self.pending.push(frame);
        if !last && self.last_send.elapsed() < SEND_INTERVAL {
            return Ok(());
        }
        self.last_send = Instant::now();
        let bunch = std::mem::take(&mut self.pending);
        let sent = self.frames.as_ref().is_some_and(|f| f.send(bunch).is_ok());
        if sent {
            Ok(())
        } else {
            // The writer stopped on an error: report it.
            self.close()
                .and(Err(Error::Recording("the writer thread stopped".into())))
        }
    }

    /// Waits until the writer has drawn and flushed everything, and reports its error.
    fn close(&mut self) -> Result<()> {
        self.frames = None;
        match self.writer.take() {
            Some(w) => w
                .join()
                .map_err(|_| Error::Recording("the writer thread panicked".into()))?,
            None => Ok(()),
        }
    }
}

impl EpisodeObserver for Recorder {
    fn step(&mut self, view: &StepView) -> Result<()> {
        let outcome = view.outcome;
        let bounds = std::mem::take(&mut self.first).then(|| {
            let mut bounds = Bounds::default();
            for p in view.probe_poses.iter().chain(view.link_poses) {
                bounds.add(p.translation.to_array());
            }
            // Bodies' footprints whole, not their centres only (a pushed object at the
            // picture's edge); their height would make a planar scene look 3-D. Where bodies
            // are pushed to a target, room for them about it (each object there, and a
            // pusher of its size behind it).
            let mut reach = 0.0f32;
            let mut top = f32::NEG_INFINITY;
            for (link, origin, shape) in &self.bodies {
                if let Some(pose) = view.link_poses.get(*link) {
                    let aabb = shape.compute_aabb(&(*pose * *origin));
                    let z = pose.translation.z;
                    bounds.add([aabb.mins.x, aabb.mins.y, z]);
                    bounds.add([aabb.maxs.x, aabb.maxs.y, z]);
                    if self.free_bodies.contains(link) {
                        reach += aabb.half_extents().x.max(aabb.half_extents().y) * 4.0;
                    }
                    top = top.max(aabb.maxs.z);
                }
            }
            // A planar picture is seen from above, where the bodies would hide the rollouts
            // drawn through them: they are drawn just above the bodies' tops. (An arm's scene
            // is seen from the side, its rollouts where its tool goes.)
            if self.pushes && top.is_finite() && bounds.flat() {
                self.overlay = Some(top + 1e-3);
            }
            if let (Some([Some(x), Some(y), _]), true) = (self.target, self.pushes) {
                let z = view.link_poses.first().map_or(0.0, |p| p.translation.z);
                let (x, y) = (x as f32, y as f32);
                bounds.add([x - reach, y - reach, z]);
                bounds.add([x + reach, y + reach, z]);
            }
            let (mut sum, mut count) = ([0.0f64; 2], 0usize);
            for r in &outcome.rollouts {
                for p in &r.path {
                    bounds.add(*p);
                    sum[0] += p[0] as f64;
                    sum[1] += p[1] as f64;
                    count += 1;
                }
            }
            let root = view
                .link_poses
                .first()
                .or(view.probe_poses.first())
                .map_or([0.0; 2], |p| {
                    [p.translation.x as f64, p.translation.y as f64]
                });
            let n = count.max(1) as f64;
            let facing = [sum[0] / n - root[0], sum[1] / n - root[1]];
            if let Some(l) = &outcome.laplace {
                l.modes
                    .iter()
                    .flat_map(|m| &m.trace)
                    .for_each(|p| bounds.add(*p));
            }
            (bounds, facing)
        });

        let key = StreamKey {
            seed: self.settings.seed,
            purpose: Purpose::Record,
            episode: self.episode,
            step: view.step as u64,
            index: 0,
        };
        let chosen = select_rollouts(&outcome.rollouts, self.settings.max_rollouts, key);
        let best = outcome
            .rollouts
            .iter()
            .map(|r| r.log_weight)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut drawn = DrawnRollouts {
            strips: Vec::with_capacity(chosen.len()),
            colors: Vec::with_capacity(chosen.len()),
            deaths: Vec::new(),
            bodies: Vec::new(),
            body_colors: Vec::new(),
        };
        let lifted = |mut strip: Strip| {
            if let Some(z) = self.overlay {
                strip.iter_mut().for_each(|p| p[2] = z);
            }
            strip
        };
        for &i in &chosen {
            let r = &outcome.rollouts[i];
            if r.path.len() < 2 {
                continue;
            }
            drawn.strips.push(lifted(thin(&r.path, MAX_SEGMENTS)));
            let color = if r.alive() {
                let c = viridis((r.log_weight - best).exp());
                rerun::Color::from_rgb(c[0], c[1], c[2])
            } else {
                drawn.deaths.extend(r.path.last().copied());
                rgba(KILLED)
            };
            drawn.colors.push(color);
            let bodies = r.bodies.len() / r.path.len();
            for b in 0..bodies {
                let path: Strip = r.bodies.iter().skip(b).step_by(bodies).copied().collect();
                drawn.bodies.push(lifted(thin(&path, MAX_SEGMENTS)));
                drawn.body_colors.push(color);
            }
        }
        let modes = outcome.laplace.as_ref().map(|l| {
            let traces = l.modes.iter().map(|m| m.trace.clone()).collect();
            let labels = l
                .modes
                .iter()
                .enumerate()
                .map(|(i, m)| format!("mode {i}: S = {:.3}", m.action))
                .collect();
            (traces, labels)
        });
        let e = &outcome.estimate;
        let metrics = Some([
            e.cost_to_go,
            e.ess,
            outcome.last_draw_ess,
            e.pareto_k,
            e.alive_fraction,
            view.cost_so_far,
        ]);
        self.send(
            Frame {
                died: false,
                step: view.step,
                time: view.time,
                bounds,
                plant: Some(PlantFrame {
                    probes: view.probe_poses.to_vec(),
                    links: view.link_poses.to_vec(),
                    trace: view.trace,
                }),
                rollouts: Some(drawn),
                modes,
                metrics,
                control: e.control.clone(),
            },
            false,
        )
    }

    fn finish(&mut self, end: &EpisodeEnd, report: &EpisodeReport) -> Result<()> {
        self.end(end, report.steps, !report.survived)
    }
}

impl Recorder {
    /// Draws the final state `end`, reached after `steps` control steps (`died`: the plant
    /// died there), and waits until everything is written. What [`EpisodeObserver::finish`]
    /// does with an episode's report, for a loop of the caller's own; a recorder dropped
    /// without it still writes every frame it was given.
    pub fn end(&mut self, end: &EpisodeEnd, steps: usize, died: bool) -> Result<()> {
        // The final state, one step after the last control.
        self.send(
            Frame {
                died,
                step: steps,
                time: steps as f64 * self.dt,
                bounds: None,
                plant: Some(PlantFrame {
                    probes: end.probe_poses.to_vec(),
                    links: end.link_poses.to_vec(),
                    trace: end.trace,
                }),
                rollouts: None,
                modes: None,
                metrics: None,
                control: Vec::new(),
            },
            true,
        )?;
        self.close()
    }
}

/// The plant's probe and link poses in `state` and its traced point, read from a replica.
fn posed<P: Plant>(problem: &Problem<P>, state: &PlantState) -> (Vec<Pose>, Vec<Pose>, [f32; 3]) {
    let plant = &problem.plant;
    let mut world = plant.batch(1, problem.dt);
    world.restore(0, state);
    let mut probes = vec![Pose::IDENTITY; plant.probes().len()];
    world.probe_poses(0, &mut probes);
    let mut links = vec![Pose::IDENTITY; plant.link_count()];
    world.link_poses(0, &mut links);
    let trace = world.trace_point(0, &probes);
    (probes, links, trace)
}

/// A recorder that goes out of scope hands its last frames to the writer and waits for it,
/// so that a caller's early return or `?` loses nothing already drawn.
impl Drop for Recorder {
    fn drop(&mut self) {
        if self.writer.is_none() {
            return;
        }
        if !self.pending.is_empty()
            && let Some(frames) = &self.frames
        {
            let _ = frames.send(std::mem::take(&mut self.pending));
        }
        if let Err(e) = self.close() {
            eprintln!("warning: the recording may be incomplete: {e}");
        }
    }
}

/// The Rerun side: owns the stream and what is static.
struct Writer {
    stream: RecordingStream,
    /// `control/<channel>`, in channel order.
    control_paths: Vec<String>,
    scene: Scene,
    trajectory: Vec<[f32; 3]>,
    /// The free bodies' paths, with their links.
    object_paths: Vec<(usize, Vec<[f32; 3]>)>,
}

impl Writer {
    fn flush(&self) -> Result<()> {
        self.stream
            .flush_blocking()
            .map_err(|e| Error::Recording(e.to_string()))
    }

    fn log_static(&self) -> Result<()> {
        let rec = &self.stream;
        // At the root: the 3-D view's space is the root's, so that the transform of `world`
        // (a planar picture's stretch) applies.
        check(rec.log_static("/", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP()))?;
        let series = |path: &str, name: &str, color: [u8; 3]| {
            check(
                rec.log_static(
                    path,
                    &rerun::SeriesLines::new()
                        .with_names([name])
                        .with_colors([rerun::Color::from_rgb(color[0], color[1], color[2])]),
                ),
            )
        };
        series(entity::COST_TO_GO, "J = -lambda log psi", [31, 119, 180])?;
        series(entity::ESS, "effective sample size", [44, 160, 44])?;
        series(
            entity::ESS_LAST_DRAW,
            "ESS of the last draw",
            [188, 189, 34],
        )?;
        series(entity::PARETO_K, "weight tail shape k", [23, 190, 207])?;
        series(entity::ALIVE_FRACTION, "alive fraction", [214, 39, 40])?;
        series(entity::COST, "cost so far", [148, 103, 189])?;
        for name in &self.scene.channels {
            series(&control_path(name), &format!("u {name}"), [255, 127, 14])?;
        }
        // Each probe's geometry in its own frame; `world/plant/probe_<i>` is posed every step.
        let solid_probes = self.scene.visuals.is_empty();
        for (i, shape) in self.scene.probes.iter().enumerate() {
            let path = format!("{}/shape", probe_path(i));
            log_shape(rec, &path, &**shape, &Pose::IDENTITY, PLANT, solid_probes)?;
        }
        // Each visual in its own frame too; `world/plant/visual_<i>` is posed every step.
        for (i, v) in self.scene.visuals.iter().enumerate() {
            let path = format!("{}/shape", visual_path(i));
            log_shape(rec, &path, &*v.shape, &Pose::IDENTITY, v.color, true)?;
        }
        check(
            rec.log_static(
                format!("{}/marker", probe_path(0)),
                &rerun::Points3D::new([[0.0f32; 3]])
                    .with_radii([rerun::Radius::new_ui_points(5.0)])
                    .with_colors([rgba(PLANT)]),
            ),
        )
    }

    /// Obstacles are drawn once. Those of a size comparable to the region the first step
    /// explores are drawn whole; larger ones (a slit wall 1000 long, which would shrink the
    /// view to nothing) are clipped to the whole picture. Returns what the picture frames:
    /// the explored region, the obstacles drawn whole and the target.
    fn log_obstacles(&self, explored: Bounds) -> Result<Bounds> {
        let hazards = &self.scene.hazards;
        let regions = || {
            hazards
                .obstacles()
                .iter()
                .chain(hazards.potentials.iter().map(|(r, _)| r))
        };
        let mut bounds = explored;
        let scale = 10.0 * explored.extent().max(1.0);
        for region in regions() {
            let aabb = region.shape().compute_aabb(region.pose());
            if (aabb.maxs - aabb.mins).max_element() as f64 <= scale {
                bounds.add(aabb.mins.to_array());
                bounds.add(aabb.maxs.to_array());
            }
        }
        let planar = explored.flat();
        let mut framed = bounds;
        if let Some([Some(x), Some(y), z]) = self.scene.target {
            framed.add([x, y, z.unwrap_or(explored.min[2])].map(|v| v as f32));
        }
        // A margin, so that what frames the action (a wall beyond an opening) shows.
        for i in 0..3 {
            let margin = 0.08 * (framed.max[i] - framed.min[i]).max(0.0);
            framed.min[i] -= margin;
            framed.max[i] += margin;
        }
        if planar {
            // A planar picture is framed in the plane: walls standing in it reach out of it.
            framed.min[2] = explored.min[2];
            framed.max[2] = explored.max[2];
        }
        let bounds = bounds.padded();
        let rec = &self.stream;
        for (i, region) in hazards.obstacles().iter().enumerate() {
            log_region(rec, entity::OBSTACLES, i, region, OBSTACLE, &bounds)?;
        }
        for (i, (region, _)) in hazards.potentials.iter().enumerate() {
            log_region(rec, entity::POTENTIALS, i, region, POTENTIAL, &bounds)?;
        }
        if self.scene.drift.iter().any(Option::is_some) {
            log_pinned(
                rec,
                entity::HORIZON_END,
                self.scene.end,
                HORIZON_END,
                &bounds,
                planar,
                "horizon end",
            )?;
        }
        if let Some(target) = self.scene.target {
            log_pinned(
                rec,
                entity::TARGET,
                target,
                TARGET,
                &bounds,
                planar,
                "target",
            )?;
        }
        Ok(framed)
    }

    fn draw(&mut self, frame: Frame) -> Result<()> {
        let rec = &self.stream;
        rec.set_time_sequence("step", frame.step as i64);
        rec.set_duration_secs("sim_time", frame.time);
        if let Some((b, facing)) = frame.bounds {
            if let Some(drawn) = &frame.rollouts {
                check(
                    rec.log_static(
                        format!("{}/deaths", entity::FIRST_ROLLOUTS),
                        &rerun::Points3D::new(drawn.deaths.iter().copied())
                            .with_colors([rgba(DEATH)])
                            .with_radii([rerun::Radius::new_ui_points(3.0)]),
                    ),
                )?;
                let faded = |colors: &[rerun::Color]| -> Vec<rerun::Color> {
                    colors
                        .iter()
                        .map(|c| {
                            let [r, g, b, _] = c.to_array();
                            rerun::Color::from_unmultiplied_rgba(r, g, b, 90)
                        })
                        .collect()
                };
                check(
                    rec.log_static(
                        entity::FIRST_ROLLOUTS,
                        &rerun::LineStrips3D::new(drawn.strips.iter().cloned())
                            .with_colors(faded(&drawn.colors))
                            .with_radii([rerun::Radius::new_ui_points(1.0)]),
                    ),
                )?;
                if !drawn.bodies.is_empty() {
                    check(
                        rec.log_static(
                            entity::FIRST_OBJECT_ROLLOUTS,
                            &rerun::LineStrips3D::new(drawn.bodies.iter().cloned())
                                .with_colors(faded(&drawn.body_colors))
                                .with_radii([rerun::Radius::new_ui_points(1.0)]),
                        ),
                    )?;
                }
            }
            let b = self.log_obstacles(b)?;
            let stretch = b.stretch(self.scene.drift);
            if stretch != [1.0; 3] {
                check(rec.log_static(
                    "world",
                    &rerun::Transform3D::from_scale(stretch.map(|s| s as f32)),
                ))?;
            }
            let eye = b.scaled(stretch).eye(facing);
            let (msgs, activate) = view::blueprint(&self.scene.channels, &eye)?;
            rec.send_blueprint(msgs, activate);
        }
        if let Some(plant) = frame.plant {
            self.trajectory.push(plant.trace);
            for (i, pose) in plant.probes.iter().enumerate() {
                check(rec.log(probe_path(i), &transform(pose)))?;
            }
            for (i, v) in self.scene.visuals.iter().enumerate() {
                if let Some(link) = plant.links.get(v.link) {
                    check(rec.log(visual_path(i), &transform(&(*link * v.origin))))?;
                }
            }
            for (i, (link, path)) in self.object_paths.iter_mut().enumerate() {
                if let Some(pose) = plant.links.get(*link) {
                    path.push(pose.translation.to_array());
                    check(
                        rec.log(
                            format!("{}/{i}", entity::OBJECT_PATHS),
                            &rerun::LineStrips3D::new([path.as_slice()])
                                .with_colors([rgba(OBJECT_PATH)])
                                .with_radii([rerun::Radius::new_ui_points(2.0)]),
                        ),
                    )?;
                }
            }
            check(
                rec.log(
                    entity::TRAJECTORY,
                    &rerun::LineStrips3D::new([self.trajectory.as_slice()])
                        .with_colors([rgba(TRAJECTORY)])
                        .with_radii([rerun::Radius::new_ui_points(2.0)]),
                ),
            )?;
            if frame.died {
                check(
                    rec.log(
                        entity::EPISODE_DEATH,
                        &rerun::Points3D::new([plant.trace])
                            .with_colors([rgba(DEATH)])
                            .with_radii([rerun::Radius::new_ui_points(7.0)])
                            .with_labels(["the plant died here"]),
                    ),
                )?;
            }
        }
        if let Some(drawn) = frame.rollouts {
            check(
                rec.log(
                    entity::ROLLOUTS,
                    &rerun::LineStrips3D::new(drawn.strips)
                        .with_colors(drawn.colors)
                        .with_radii([rerun::Radius::new_ui_points(1.5)]),
                ),
            )?;
            if !drawn.bodies.is_empty() {
                check(
                    rec.log(
                        entity::OBJECT_ROLLOUTS,
                        &rerun::LineStrips3D::new(drawn.bodies)
                            .with_colors(drawn.body_colors)
                            .with_radii([rerun::Radius::new_ui_points(1.0)]),
                    ),
                )?;
            }
            check(
                rec.log(
                    entity::DEATHS,
                    &rerun::Points3D::new(drawn.deaths)
                        .with_colors([rgba(DEATH)])
                        .with_radii([rerun::Radius::new_ui_points(3.0)]),
                ),
            )?;
        }
        if let Some((traces, labels)) = frame.modes {
            check(
                rec.log(
                    entity::LAPLACE,
                    &rerun::LineStrips3D::new(traces)
                        .with_colors([rgba(LAPLACE)])
                        .with_radii([rerun::Radius::new_ui_points(1.5)])
                        .with_labels(labels),
                ),
            )?;
        }
        let metrics = [
            entity::COST_TO_GO,
            entity::ESS,
            entity::ESS_LAST_DRAW,
            entity::PARETO_K,
            entity::ALIVE_FRACTION,
            entity::COST,
        ];
        let values = frame.metrics.iter().flatten().copied();
        let scalars = metrics.iter().copied().zip(values);
        let controls = self.control_paths.iter().map(String::as_str);
        for (path, v) in scalars.chain(controls.zip(frame.control)) {
            // A gap in the plot where the value is undefined (every rollout died).
            let v = if v.is_finite() { v } else { f64::NAN };
            check(rec.log(path, &rerun::Scalars::single(v)))?;
        }
        Ok(())
    }
}

/// `world/plant/probe_<i>`: one collision shape of the plant (an arm has one or more per link).
pub fn probe_path(i: usize) -> String {
    format!("{}/probe_{i}", entity::PLANT)
}

/// `world/plant/visual_<i>`: one visual element of a link (a URDF `<visual>`; a mesh file with
/// several sub-meshes gives one per sub-mesh), in file order.
pub fn visual_path(i: usize) -> String {
    format!("{}/visual_{i}", entity::PLANT)
}

fn control_path(channel: &str) -> String {
    format!("{}/{channel}", entity::CONTROL)
}

fn check(r: rerun::RecordingStreamResult<()>) -> Result<()> {
    r.map_err(|e| Error::Recording(e.to_string()))
}

fn rgba(c: [u8; 4]) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3])
}

fn transform(pose: &Pose) -> rerun::Transform3D {
    let q = pose.rotation;
    rerun::Transform3D::from_translation_rotation(
        pose.translation.to_array(),
        rerun::Quaternion::from_xyzw([q.x, q.y, q.z, q.w]),
    )
}

/// An axis-aligned box of the points seen, for clipping what extends far beyond them.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    min: [f64; 3],
    max: [f64; 3],
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        }
    }
}

impl Bounds {
    fn add(&mut self, p: [f32; 3]) {
        for (i, v) in p.into_iter().enumerate() {
            self.min[i] = self.min[i].min(v as f64);
            self.max[i] = self.max[i].max(v as f64);
        }
    }

    /// A camera that frames them, looking the way `facing` goes.
    fn eye(&self, facing: [f64; 2]) -> view::Eye {
        if self.min[0] > self.max[0] {
            return view::Eye::framing([-1.0; 3], [1.0; 3], facing);
        }
        view::Eye::framing(self.min, self.max, facing)
    }

    /// Whether the points lie in a horizontal plane (no spread in z).
    fn flat(&self) -> bool {
        let side = (self.max[0] - self.min[0]).max(self.max[1] - self.min[1]);
        self.max[2] - self.min[2] <= 0.01 * side
    }

    /// The scale per axis of a planar picture (x right, y up) that stretches an axis the plant
    /// drifts along (`drift`) until the points fill a 16:9 picture, at most 100-fold: a slit
    /// problem's time axis is short beside the spread of the rollouts across it, and time has
    /// no unit in common with position. Ones for a picture in 3-D, or without such an axis.
    fn stretch(&self, drift: [Option<f64>; 3]) -> [f64; 3] {
        let mut scale = [1.0; 3];
        if self.min[0] > self.max[0] || !self.flat() {
            return scale;
        }
        let side = [self.max[0] - self.min[0], self.max[1] - self.min[1]];
        let wanted = [side[1] * 16.0 / 9.0, side[0] * 9.0 / 16.0];
        if let [Some(_), None] | [None, Some(_)] = [drift[0], drift[1]] {
            let i = if drift[0].is_some() { 0 } else { 1 };
            if side[i] > 0.0 {
                scale[i] = (wanted[i] / side[i]).clamp(1.0, 100.0);
            }
        }
        scale
    }

    /// The bounds in a frame scaled by `scale` per axis.
    fn scaled(&self, scale: [f64; 3]) -> Self {
        if self.min[0] > self.max[0] {
            return *self;
        }
        Self {
            min: [0, 1, 2].map(|i| self.min[i] * scale[i]),
            max: [0, 1, 2].map(|i| self.max[i] * scale[i]),
        }
    }

    /// The largest side (0 when empty).
    fn extent(&self) -> f64 {
        (0..3)
            .map(|i| self.max[i] - self.min[i])
            .fold(0.0, f64::max)
    }

    /// Grown by the largest extent on every side (at least 1 m): generous, so that walls
    /// framing an opening stay in view, yet finite.
    fn padded(&self) -> Self {
        if self.min[0] > self.max[0] {
            return Self {
                min: [-1.0; 3],
                max: [1.0; 3],
            };
        }
        let pad = self.extent().max(1.0);
        // A planar problem (no spread in z) gets thin slabs, seen from above.
        let flat = self.max[2] - self.min[2] <= 0.01 * pad;
        let pad_on = |i: usize| if i == 2 && flat { 0.05 * pad } else { pad };
        Self {
            min: [0, 1, 2].map(|i| self.min[i] - pad_on(i)),
            max: [0, 1, 2].map(|i| self.max[i] + pad_on(i)),
        }
    }

    /// The part of an axis-aligned box inside the bounds, if any.
    fn clip(&self, center: [f64; 3], half: [f64; 3]) -> Option<([f64; 3], [f64; 3])> {
        let mut c = [0.0; 3];
        let mut h = [0.0; 3];
        for i in 0..3 {
            let lo = (center[i] - half[i]).max(self.min[i]);
            let hi = (center[i] + half[i]).min(self.max[i]);
            if lo > hi {
                return None;
            }
            c[i] = 0.5 * (lo + hi);
            h[i] = 0.5 * (hi - lo);
        }
        Some((c, h))
    }
}

/// A set given by the values it pins world axes to (`None`: free along that axis), clipped
/// to `bounds`: a point (drawn as a labelled marker), a line, or a plane (its outline).
fn log_pinned(
    rec: &RecordingStream,
    path: &str,
    pinned: [Option<f64>; 3],
    color: [u8; 4],
    bounds: &Bounds,
    planar: bool,
    label: &str,
) -> Result<()> {
    let center = pinned.map(|p| p.unwrap_or(0.0));
    let half = pinned.map(|p| if p.is_some() { 0.0 } else { f64::MAX / 4.0 });
    let Some((c, h)) = bounds.clip(center, half) else {
        return Ok(());
    };
    // The free axes that show: a planar picture's z is seen edge-on.
    let free: Vec<usize> = (0..3)
        .filter(|&i| pinned[i].is_none() && !(i == 2 && planar))
        .collect();
    let at = |signs: &[f64]| {
        let mut p = c;
        for (&i, s) in free.iter().zip(signs) {
            p[i] += s * h[i];
        }
        p.map(|v| v as f32)
    };
    let radius = rerun::Radius::new_ui_points(2.0);
    match free.len() {
        0 => check(
            rec.log_static(
                path,
                &rerun::Points3D::new([at(&[])])
                    .with_colors([rgba(color)])
                    .with_radii([rerun::Radius::new_ui_points(7.0)])
                    .with_labels([label]),
            ),
        ),
        1 => check(
            rec.log_static(
                path,
                &rerun::LineStrips3D::new([[at(&[-1.0]), at(&[1.0])]])
                    .with_colors([rgba(color)])
                    .with_radii([radius])
                    .with_labels([label]),
            ),
        ),
        2 => {
            let corners = [
                [-1.0, -1.0],
                [1.0, -1.0],
                [1.0, 1.0],
                [-1.0, 1.0],
                [-1.0, -1.0],
            ];
            check(
                rec.log_static(
                    path,
                    &rerun::LineStrips3D::new([corners.map(|s| at(&s))])
                        .with_colors([rgba(color)])
                        .with_radii([radius])
                        .with_labels([label]),
                ),
            )
        }
        // Free along every axis: nothing to show.
        _ => Ok(()),
    }
}

/// One killing set or potential at `PARENT/<kind>_<i>`; axis-aligned boxes are clipped.
fn log_region(
    rec: &RecordingStream,
    parent: &str,
    i: usize,
    region: &Region,
    color: [u8; 4],
    bounds: &Bounds,
) -> Result<()> {
    if let Some((center, half)) = region.as_box() {
        let Some((c, h)) = bounds.clip(center, half) else {
            return Ok(());
        };
        let path = format!("{parent}/box_{i}");
        let (c, h) = ([c.map(|v| v as f32)], [h.map(|v| v as f32)]);
        check(
            rec.log_static(
                path.as_str(),
                &rerun::Boxes3D::from_centers_and_half_sizes(c, h)
                    .with_colors([rgba(color)])
                    .with_fill_mode(rerun::FillMode::Solid),
            ),
        )?;
        // Its edges, at a width that stays visible edge-on (a thin wall seen from above).
        return check(
            rec.log_static(
                format!("{path}/edges"),
                &rerun::Boxes3D::from_centers_and_half_sizes(c, h)
                    .with_colors([rgba([color[0], color[1], color[2], 255])])
                    .with_fill_mode(rerun::FillMode::MajorWireframe)
                    .with_radii([rerun::Radius::new_ui_points(2.5)]),
            ),
        );
    }
    log_shape(
        rec,
        &format!("{parent}/shape_{i}"),
        region.shape(),
        region.pose(),
        color,
        true,
    )
}

/// Draws a parry shape at `pose` as the matching Rerun primitive (boxes, ellipsoids,
/// capsules, cylinders, triangle meshes, convex hulls as meshes or their edges); any other
/// shape as its bounding box.
fn log_shape(
    rec: &RecordingStream,
    path: &str,
    shape: &dyn Shape,
    pose: &Pose,
    color: [u8; 4],
    solid: bool,
) -> Result<()> {
    let t = pose.translation.to_array();
    let q = pose.rotation;
    let quat = rerun::Quaternion::from_xyzw([q.x, q.y, q.z, q.w]);
    let fill = if solid {
        rerun::FillMode::Solid
    } else {
        rerun::FillMode::MajorWireframe
    };
    if let Some(c) = shape.as_cuboid() {
        return check(
            rec.log_static(
                path,
                &rerun::Boxes3D::from_centers_and_half_sizes([t], [c.half_extents.to_array()])
                    .with_quaternions([quat])
                    .with_colors([rgba(color)])
                    .with_fill_mode(fill),
            ),
        );
    }
    if let Some(b) = shape.as_ball() {
        return check(
            rec.log_static(
                path,
                &rerun::Ellipsoids3D::from_centers_and_radii([t], [b.radius])
                    .with_colors([rgba(color)])
                    .with_fill_mode(fill),
            ),
        );
    }
    if let Some(c) = shape.as_capsule() {
        let a = (*pose * c.segment.a).to_array();
        let b = (*pose * c.segment.b).to_array();
        return check(
            rec.log_static(
                path,
                &rerun::Capsules3D::from_endpoints_and_radii([a], [b], [c.radius])
                    .with_colors([rgba(color)])
                    .with_fill_mode(fill),
            ),
        );
    }
    if let Some(c) = shape.as_cylinder() {
        // parry's cylinders stand on y, Rerun's on z.
        let to_y = parry3d::math::Rotation::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        let r = q * to_y;
        return check(
            rec.log_static(
                path,
                &rerun::Cylinders3D::from_lengths_and_radii([2.0 * c.half_height], [c.radius])
                    .with_centers([t])
                    .with_quaternions([rerun::Quaternion::from_xyzw([r.x, r.y, r.z, r.w])])
                    .with_colors([rgba(color)])
                    .with_fill_mode(fill),
            ),
        );
    }
    if let Some(m) = shape.as_trimesh() {
        let vertices: Vec<[f32; 3]> = m
            .vertices()
            .iter()
            .map(|v| (*pose * *v).to_array())
            .collect();
        return check(
            rec.log_static(
                path,
                &rerun::Mesh3D::new(vertices)
                    .with_triangle_indices(
                        m.indices().iter().map(|t| rerun::TriangleIndices(t.into())),
                    )
                    .with_albedo_factor(*rgba(color)),
            ),
        );
    }
    // A hull cut down to its vertex budget is drawn without its growth (a few millimetres).
    let hull = shape
        .as_convex_polyhedron()
        .or_else(|| shape.as_round_convex_polyhedron().map(|r| &r.inner_shape));
    if let Some(c) = hull {
        // A mesh link's collision hull: solid, or its edges as thin lines.
        if solid {
            let (vertices, triangles) = c.to_trimesh();
            let vertices: Vec<[f32; 3]> =
                vertices.iter().map(|v| (*pose * *v).to_array()).collect();
            return check(
                rec.log_static(
                    path,
                    &rerun::Mesh3D::new(vertices)
                        .with_triangle_indices(
                            triangles.iter().map(|t| rerun::TriangleIndices(t.into())),
                        )
                        .with_albedo_factor(*rgba(color)),
                ),
            );
        }
        let points = c.points();
        let edges = c.edges().iter().map(|e| {
            let [a, b] = e.vertices.map(|i| (*pose * points[i as usize]).to_array());
            [a, b]
        });
        return check(
            rec.log_static(
                path,
                &rerun::LineStrips3D::new(edges)
                    .with_colors([rgba([color[0], color[1], color[2], 90])])
                    .with_radii([rerun::Radius::new_ui_points(0.5)]),
            ),
        );
    }
    // Any other shape: its bounding box, unlabelled (a label per link clutters the view).
    let aabb = shape.compute_aabb(pose);
    check(
        rec.log_static(
            path,
            &rerun::Boxes3D::from_centers_and_half_sizes(
                [aabb.center().to_array()],
                [aabb.half_extents().to_array()],
            )
            .with_colors([rgba(color)])
            .with_fill_mode(fill),
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollouts(log_weights: &[f64]) -> Vec<Rollout> {
        log_weights.iter().map(|&w| Rollout::weighted(w)).collect()
    }

    fn key(step: u64) -> StreamKey {
        StreamKey {
            seed: 7,
            purpose: Purpose::Record,
            episode: 0,
            step,
            index: 0,
        }
    }

    #[test]
    fn the_cap_keeps_the_heaviest_half_and_samples_the_rest() {
        // Weights 0..100 in scrambled order, every third one killed.
        let w: Vec<f64> = (0..100)
            .map(|i| {
                let v = ((i * 37) % 100) as f64;
                if i % 3 == 0 { f64::NEG_INFINITY } else { v }
            })
            .collect();
        let r = rollouts(&w);
        let chosen = select_rollouts(&r, 10, key(0));
        assert_eq!(chosen.len(), 10);
        assert!(chosen.windows(2).all(|p| p[0] < p[1]), "distinct, in order");
        let mut alive: Vec<f64> = w.iter().copied().filter(|v| v.is_finite()).collect();
        alive.sort_by(|a, b| b.total_cmp(a));
        for top in &alive[..5] {
            assert!(chosen.iter().any(|&i| w[i] == *top), "heaviest {top} drawn");
        }
        assert_eq!(chosen, select_rollouts(&r, 10, key(0)), "seeded");
        assert_ne!(
            chosen,
            select_rollouts(&r, 10, key(1)),
            "a fresh sample per step"
        );
        assert_eq!(
            select_rollouts(&r, 100, key(0)).len(),
            100,
            "all when under the cap"
        );
        assert!(select_rollouts(&r, 0, key(0)).is_empty());
    }

    #[test]
    fn thinning_keeps_the_ends_and_at_most_the_segments_asked() {
        let path: Vec<[f32; 3]> = (0..101).map(|i| [i as f32, 0.0, 0.0]).collect();
        let t = thin(&path, 25);
        assert_eq!(t.len(), 26);
        assert_eq!((t[0], t[25]), (path[0], path[100]));
        assert!(t.windows(2).all(|p| p[1][0] - p[0][0] == 4.0));
        // 51 points: stride 2, 25 segments; 52: stride 3 lands on the end; 53: stride 3 and
        // the end point added.
        assert_eq!(thin(&path[..51], 25).len(), 26);
        assert_eq!(thin(&path[..52], 25).len(), 18);
        let t = thin(&path[..53], 25);
        assert_eq!((t.len(), *t.last().unwrap()), (19, path[52]));
        assert_eq!(thin(&path[..10], 25), path[..10].to_vec());
    }

    /// A slit problem's picture (x the time axis, 2 long; y spread over 15) stretches x until
    /// the picture is 16:9; a picture in 3-D, or one without a drifting axis, is not
    /// stretched, and the stretch is at most 100-fold.
    #[test]
    fn a_planar_picture_stretches_its_drifting_axis_to_16_by_9() {
        let b = Bounds {
            min: [0.0, -7.0, 0.0],
            max: [2.0, 8.0, 0.0],
        };
        let drift = [Some(1.0), None, None];
        let s = b.stretch(drift);
        assert!((s[0] - 15.0 * 16.0 / 9.0 / 2.0).abs() < 1e-12, "{s:?}");
        assert_eq!(&s[1..], &[1.0, 1.0]);
        assert_eq!(b.stretch([None; 3]), [1.0; 3]);
        let solid = Bounds {
            max: [2.0, 8.0, 3.0],
            ..b
        };
        assert_eq!(solid.stretch(drift), [1.0; 3]);
        let thin = Bounds {
            max: [0.01, 8.0, 0.0],
            ..b
        };
        assert_eq!(thin.stretch(drift)[0], 100.0);
        // Already wide: left alone.
        let wide = Bounds {
            max: [40.0, 8.0, 0.0],
            ..b
        };
        assert_eq!(wide.stretch(drift), [1.0; 3]);
    }

    #[test]
    fn the_colour_map_runs_from_dark_to_light() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[8]);
        assert_eq!(viridis(f64::NAN), VIRIDIS[0]);
        let luma = |c: [u8; 3]| 0.3 * c[0] as f64 + 0.59 * c[1] as f64 + 0.11 * c[2] as f64;
        let l: Vec<f64> = (0..=20).map(|i| luma(viridis(i as f64 / 20.0))).collect();
        assert!(l.windows(2).all(|p| p[1] > p[0]), "{l:?}");
    }
}
