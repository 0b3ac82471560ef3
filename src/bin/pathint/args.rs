//! The command line's arguments (clap), shared by the commands.

use super::*;

#[derive(Args)]
pub(crate) struct InspectArgs {
    /// The robot (a .urdf file).
    pub(crate) urdf: PathBuf,
    /// A folder in which `package://NAME/...` meshes are looked up as NAME/...; repeatable.
    /// Also searched: each ROS_PACKAGE_PATH entry, the URDF's folder and the folders above.
    #[arg(long = "package-path", value_name = "DIR")]
    pub(crate) package_paths: Vec<PathBuf>,
    /// Joint values NAME=VALUE,... (rad or m), or the name of one of the SRDF's group
    /// states (e.g. `default`, as a scenario's `plant.start`); unset joints are at 0, or at
    /// the nearer limit when 0 is outside their limits. Values given outside the limits are
    /// used as given, with a warning.
    #[arg(long, value_name = "NAME=VALUE,...|STATE", value_delimiter = ',', value_parser = parse_joint_value)]
    pub(crate) q: Vec<JointValue>,
    /// The robot's SRDF, for `--q STATE` [default: the robot package's
    /// `srdf/<urdf stem>.srdf`, or one beside the URDF].
    #[arg(long, value_name = "FILE")]
    pub(crate) srdf: Option<PathBuf>,
    /// The link whose world pose is reported (any link, frames on fixed joints too)
    /// [default: the tool frame: the end of the longest chain of revolute and continuous
    /// joints, as far along fixed joints as any; the file's last link if none].
    #[arg(long)]
    pub(crate) link: Option<String>,
    /// Vertex budget of mesh links' collision hulls, or `all` to keep them whole (as the
    /// scenario key plant.hull_vertices); each hull cut down is listed with how far its
    /// collision shape reaches beyond the mesh's hull.
    #[arg(long, value_name = "N|all", default_value_t = HullBudget(Some(pathint::plant::DEFAULT_HULL_VERTICES)), value_parser = parse_hull_budget)]
    pub(crate) hull_vertices: HullBudget,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

/// `--hull-vertices`: a budget, or `None` for whole hulls.
#[derive(Clone, Copy)]
pub(crate) struct HullBudget(pub(crate) Option<usize>);

impl std::fmt::Display for HullBudget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(n) => write!(f, "{n}"),
            None => write!(f, "all"),
        }
    }
}

pub(crate) fn parse_hull_budget(s: &str) -> std::result::Result<HullBudget, String> {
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

pub(crate) fn parse_assignment(s: &str) -> std::result::Result<(String, f64), String> {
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

/// One piece of `inspect --q`.
#[derive(Clone, Debug)]
pub(crate) enum JointValue {
    /// `NAME=VALUE`.
    Set(String, f64),
    /// The name of an SRDF group state.
    State(String),
}

fn parse_joint_value(s: &str) -> std::result::Result<JointValue, String> {
    if s.contains('=') {
        return parse_assignment(s).map(|(name, v)| JointValue::Set(name, v));
    }
    let name = s.trim();
    if name.is_empty() {
        return Err("expected NAME=VALUE or a group state's name, got nothing".into());
    }
    Ok(JointValue::State(name.to_string()))
}

#[derive(Args)]
pub(crate) struct SweepArgs {
    /// Scenario file (TOML).
    pub(crate) scenario: PathBuf,
    /// The numeric key to sweep, by its dotted path (`noise.nu`, `task.duration`,
    /// `obstacle.1.center.0`).
    #[arg(long)]
    pub(crate) param: String,
    /// Its values, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub(crate) values: Vec<f64>,
    /// Positions on the actuated axis; the other axes sit where the drift carries the start
    /// by --time.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "-1.5,-1,-0.5,-0.25,0,0.25,0.5,1,1.5"
    )]
    pub(crate) states: Vec<f64>,
    /// Time of the states (s).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) time: f64,
    /// Rollouts per estimate [default: the scenario's controller.samples].
    #[arg(long)]
    pub(crate) samples: Option<usize>,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// Print one JSON object on stdout instead of the readable report.
    #[arg(long)]
    pub(crate) json: bool,
    /// Also write the rows: CSV, or JSON if the name ends in .json.
    #[arg(long)]
    pub(crate) table: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) shard: ShardArgs,
}

/// Splitting a study over machines: `--shard K/N --out FILE.jsonl`.
#[derive(Args)]
pub(crate) struct ShardArgs {
    /// Run only shard K of N of the command's work items (episodes, sweep values), K from 0
    /// to N-1 (Slurm: $SLURM_ARRAY_TASK_ID of --array=0-(N-1)), with the whole study's seeds
    /// and streams, and write them to --out instead of reporting; `pathint merge` makes the
    /// whole study's output of the N files.
    #[arg(long, value_name = "K/N", value_parser = parse_shard, requires = "out")]
    pub(crate) shard: Option<Shard>,
    /// With --shard: the shard's partial result, JSON lines (the name ends in .jsonl).
    #[arg(long, value_name = "FILE.jsonl", requires = "shard")]
    pub(crate) out: Option<PathBuf>,
}

impl ShardArgs {
    /// The shard and its file, when sharded.
    pub(crate) fn get(&self) -> Option<(Shard, &PathBuf)> {
        self.shard.zip(self.out.as_ref())
    }
}

pub(crate) fn parse_shard(s: &str) -> std::result::Result<Shard, String> {
    Shard::parse(s).map_err(|e| {
        e.to_string()
            .trim_start_matches(&format!("--shard {s}: "))
            .to_string()
    })
}

#[derive(Args)]
pub(crate) struct MergeArgs {
    /// The partial results of every shard (the .jsonl files of `--shard K/N --out FILE`).
    #[arg(required = true, value_name = "FILES")]
    pub(crate) files: Vec<PathBuf>,
    /// Only list the shards: complete, incomplete (failed or still running), missing or
    /// given twice; exits with 2 unless every shard is complete.
    #[arg(long)]
    pub(crate) status: bool,
    /// Print one JSON object on stdout instead of the readable report (`run`, `sweep`).
    #[arg(long)]
    pub(crate) json: bool,
    /// For a figure's study: the picture, a .svg or .png file.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// For a `sweep` or `figure slit` study: also write the rows, CSV or JSON (.json).
    #[arg(long)]
    pub(crate) table: Option<PathBuf>,
}

#[derive(Subcommand)]
pub(crate) enum FigureCommand {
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
pub(crate) struct DelayedChoiceArgs {
    /// Scenario file (TOML).
    pub(crate) scenario: PathBuf,
    /// The picture: a .svg or .png file.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Episodes drawn (each with its own plant noise, shared by both controllers).
    #[arg(long, default_value_t = 3)]
    pub(crate) episodes: usize,
    /// Rollouts per control step of the path-integral controller.
    #[arg(long, default_value_t = 1000)]
    pub(crate) samples: usize,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    pub(crate) threads: Option<usize>,
}

#[derive(Args)]
pub(crate) struct SymmetryArgs {
    /// Scenario file (TOML).
    pub(crate) scenario: PathBuf,
    /// The picture: a .svg or .png file; with --shard, the shard's partial result (.jsonl),
    /// and `pathint merge --out` draws the picture.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Estimate only shard K of N of the times (K from 0 to N-1), with the whole figure's
    /// seeds, and write them to --out (see `run --shard`).
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub(crate) shard: Option<Shard>,
    /// Times to the wall T (s), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,1.5,1,0.7,0.5")]
    pub(crate) times: Vec<f64>,
    /// First x of the grid.
    #[arg(long, default_value_t = -2.0, allow_hyphen_values = true)]
    pub(crate) from: f64,
    /// Last x of the grid.
    #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
    pub(crate) to: f64,
    /// Grid points.
    #[arg(long, default_value_t = 41)]
    pub(crate) points: usize,
    /// Rollouts per Monte Carlo estimate.
    #[arg(long, default_value_t = 20000)]
    pub(crate) samples: usize,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    pub(crate) threads: Option<usize>,
}

#[derive(Args)]
pub(crate) struct SlitArgs {
    /// Scenario file (TOML).
    pub(crate) scenario: PathBuf,
    /// The picture: a .svg or .png file; with --shard, the shard's partial result (.jsonl),
    /// and `pathint merge --out` draws the picture.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Estimate only shard K of N of the grid points (K from 0 to N-1), with the whole
    /// grid's seeds, and write them to --out (see `run --shard`).
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    pub(crate) shard: Option<Shard>,
    /// Also write the numbers: CSV, or JSON if the name ends in .json.
    #[arg(long)]
    pub(crate) table: Option<PathBuf>,
    /// Rollouts per estimate, for both Monte Carlo curves.
    #[arg(long, default_value_t = 100)]
    pub(crate) samples: usize,
    /// First start position of the grid.
    #[arg(long, default_value_t = -10.0, allow_hyphen_values = true)]
    pub(crate) from: f64,
    /// Last start position of the grid.
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub(crate) to: f64,
    /// Number of grid points.
    #[arg(long, default_value_t = 41)]
    pub(crate) points: usize,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Worker threads [default: all cores].
    #[arg(long)]
    pub(crate) threads: Option<usize>,
}

#[derive(Args)]
pub(crate) struct Common {
    /// Scenario file (TOML).
    pub(crate) scenario: PathBuf,
    /// Start position X,Y,Z, overriding the scenario's (every axis, the forward one too).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub(crate) start: Option<[f64; 3]>,
    /// For an arm: start joint positions NAME=VALUE,... (rad or m), replacing those of the
    /// scenario's plant.start; joints not named keep theirs.
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment)]
    pub(crate) q: Vec<(String, f64)>,
    /// Rollouts per estimate or control step [default: the scenario's controller.samples].
    #[arg(long)]
    pub(crate) samples: Option<usize>,
    /// Proposal of the rollouts: adaptive (a feedback law refitted to its own weighted
    /// rollouts until their ESS reaches the target), naive (uncontrolled diffusion), nominal
    /// (drift along the warm start), laplace (a mixture of drifts along the deterministic
    /// action minimisers) or deterministic (no rollouts: the lambda -> 0 control)
    /// [default: the scenario's controller.sampler, itself adaptive by default].
    #[arg(long)]
    pub(crate) sampler: Option<String>,
    /// Seed of every random stream [default: the scenario's controller.seed].
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Worker threads for the rollouts (results do not depend on it) [default: all cores].
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// Print one JSON object on stdout instead of the readable report.
    #[arg(long)]
    pub(crate) json: bool,
    /// For a URDF scenario: a folder in which `package://NAME/...` meshes are looked up as
    /// NAME/..., before the scenario's own package_paths; repeatable.
    #[arg(long = "package-path", value_name = "DIR")]
    pub(crate) package_paths: Vec<PathBuf>,
    /// Set a scenario key as if the file said it: a dotted key and a TOML value, e.g.
    /// `--set noise.lambda=0.5`, `--set controller.samples=64`, `--set
    /// task.terminal_cost.target=[0.1,0.2,0.3]` or `--set plant.control=torque` (a bare word
    /// is a string); repeatable, applied in order, before the file is checked. Not for the
    /// entries of `[[obstacle]]`-style arrays of tables.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_setting)]
    pub(crate) set: Vec<(String, String)>,
}

/// One `--set KEY=VALUE`.
pub(crate) fn parse_setting(s: &str) -> std::result::Result<(String, String), String> {
    let (key, value) = s
        .split_once('=')
        .ok_or_else(|| format!("expected KEY=VALUE, got \"{s}\""))?;
    Ok((key.trim().to_string(), value.trim().to_string()))
}

#[derive(Args)]
pub(crate) struct EstimateArgs {
    #[command(flatten)]
    pub(crate) common: Common,
    /// Time of the state (s); rollouts run from it to the scenario's duration. Independent of
    /// --start: the slit particle at t = 1.5 is `--start 1.5,Y,0 --time 1.5`.
    #[arg(long, default_value_t = 0.0)]
    pub(crate) time: f64,
    /// Control sequence for the nominal sampler: a text file with one line per time step from
    /// --time on, each the comma-separated controls of the actuated channels. Steps past its
    /// end have zero drift.
    #[arg(long)]
    pub(crate) nominal: Option<PathBuf>,
}

#[derive(Args)]
pub(crate) struct RunArgs {
    #[command(flatten)]
    pub(crate) common: Common,
    /// Number of episodes (each with independent plant and rollout noise).
    #[arg(long, default_value_t = 1)]
    pub(crate) episodes: usize,
    /// Also run a baseline controller on the same plant noise: `deterministic` (the
    /// lambda -> 0 control: the first control of the best Laplace mode, replanned every step;
    /// the mean |u| of both is compared) or `exact` (the closed form's optimal control, for a
    /// slit scenario that has one).
    #[arg(long, value_enum)]
    pub(crate) compare: Option<Baseline>,
    /// Run as a robot would: every control step keeps controller.deadline_ms on the wall
    /// clock (its draws sized and stopped to fit, whole draws only), and the plant
    /// advances at wall-clock rate, holding the previous control while a late one is
    /// computed. Results then depend on the machine's speed and load.
    #[arg(long)]
    pub(crate) realtime: bool,
    #[command(flatten)]
    pub(crate) record: RecordArgs,
    #[command(flatten)]
    pub(crate) shard: ShardArgs,
}

/// A controller run on the same plant noise as the path-integral one (`run --compare`).
#[derive(Clone, Copy, Debug, PartialEq, clap::ValueEnum)]
pub(crate) enum Baseline {
    /// The lambda -> 0 control: the first control of the best Laplace mode, replanned.
    Deterministic,
    /// The closed form's optimal control, for a slit scenario that has one.
    Exact,
}

impl Baseline {
    /// Its name on the command line.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Baseline::Deterministic => "deterministic",
            Baseline::Exact => "exact",
        }
    }
}

/// Rerun recording of one episode (the path-integral controller's).
#[derive(Args)]
pub(crate) struct RecordArgs {
    /// Write a Rerun recording of one episode to this .rrd file (open it with `rerun FILE`).
    #[arg(long, value_name = "FILE.rrd")]
    pub(crate) record: Option<PathBuf>,
    /// Stream the recording live to a Rerun viewer started from `rerun` on the PATH.
    #[arg(long, conflicts_with_all = ["record", "connect"])]
    pub(crate) spawn: bool,
    /// Stream the recording live to a running viewer: HOST:PORT or rerun+http://HOST:PORT/proxy.
    #[arg(long, value_name = "ADDR", conflicts_with = "record")]
    pub(crate) connect: Option<String>,
    /// At most this many rollouts drawn per step (the heaviest half and a random sample of
    /// the rest); the control always uses all of them.
    #[arg(long, value_name = "K", default_value_t = 100)]
    pub(crate) record_rollouts: usize,
    /// Which episode is recorded: its index (0-based), or `first-survivor`, the first episode
    /// that survives (run once more, with the same noise, once every episode has run; episode
    /// 0 when none survives).
    #[arg(long, value_name = "N|first-survivor", default_value = "0", value_parser = parse_record_episode)]
    pub(crate) record_episode: RecordEpisode,
}

/// Which episode a recording shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum RecordEpisode {
    /// This one (0-based).
    Index(usize),
    /// The first that survives.
    FirstSurvivor,
}

pub(crate) fn parse_record_episode(s: &str) -> std::result::Result<RecordEpisode, String> {
    if s == "first-survivor" {
        return Ok(RecordEpisode::FirstSurvivor);
    }
    s.parse()
        .map(RecordEpisode::Index)
        .map_err(|_| format!("`{s}` is neither an episode index (0, 1, ...) nor `first-survivor`"))
}

pub(crate) fn parse_vec3(s: &str) -> std::result::Result<[f64; 3], String> {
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
