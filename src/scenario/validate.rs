//! From the raw TOML schema to a validated [`Scenario`].

use super::schema::*;
use super::start::{Place, StartDraw};
use crate::controller::Settings;
use crate::cost::{Costs, Hazards, ObjectGoal, QuadraticCost, Region, RunningCost};
use crate::error::{Error, Result};
use crate::noise::NoiseModel;
use crate::plant::point_mass::AXES;
use crate::plant::{ControlMode, Plant, PlantState, PointMass, UrdfArm};
use crate::problem::Problem;
use crate::sampler::SamplerKind;
use nalgebra::DMatrix;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The largest coordinate or size of an obstacle or potential (m): beyond it parry's f32
/// bounding volumes overflow.
pub const GEOMETRY_LIMIT: f64 = 1e9;

/// The clearance of an obstacle the scenario gives none: [`crate::cost::ARM_CLEARANCE`] for an arm that
/// reaches, none for a point mass (whose paper results are for obstacles as they are) and
/// none in a pushing task (where the tool works at its object on the table).
fn default_clearance(plant: &PlantSpec, pushes: bool) -> f64 {
    match plant {
        PlantSpec::Urdf { .. } if !pushes => crate::cost::ARM_CLEARANCE,
        _ => 0.0,
    }
}

/// A warning for each `behind` cost whose goal is not its object's `object` cost target: a
/// push from the spot behind the object as seen from one point moves it toward that point,
/// and the two costs then pull the object to different places (changing one of them alone
/// left 0 of 3 episodes placed).
fn disagreeing_goals(running: &[RunningCost], goal: Option<&ObjectGoal>) -> Vec<String> {
    let Some(goal) = goal else {
        return Vec::new();
    };
    running
        .iter()
        .filter_map(|c| match c {
            RunningCost::Behind(b) if b.object == goal.indices && b.goal != goal.target => {
                Some(format!(
                    "the `behind` cost pushes `{}` toward [{}, {}], its `object` cost draws it \
                     to [{}, {}]: give both the same target",
                    goal.object, b.goal[0], b.goal[1], goal.target[0], goal.target[1]
                ))
            }
            _ => None,
        })
        .collect()
}

/// The plant a scenario describes.
// One is built per scenario, and moved a handful of times: the point mass's size costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone)]
pub enum PlantSpec {
    /// A point mass and its start position.
    PointMass {
        /// The validated plant.
        plant: PointMass,
        /// Start position (m).
        start: [f64; 3],
        /// Its objects' start poses `[x, y, yaw]` (m, rad), in the order of `[[object]]`.
        objects: Vec<[f64; 3]>,
    },
    /// A URDF arm and its start state (joint positions, at rest).
    Urdf {
        /// The loaded arm.
        arm: Box<UrdfArm>,
        /// Start state.
        start: PlantState,
    },
}

impl PlantSpec {
    /// The plant with `obstacles` as the supports of its free objects (a plant without any
    /// keeps worlds without them).
    fn with_supports(self, obstacles: &[Region]) -> Self {
        let free = |objects: &[crate::plant::Object]| {
            objects
                .iter()
                .any(|o| o.motion == crate::plant::Motion::Free)
        };
        let supports = || {
            crate::plant::Supports::new(
                obstacles
                    .iter()
                    .map(|r| (r.shared_shape().clone(), *r.pose()))
                    .collect(),
            )
        };
        match self {
            PlantSpec::PointMass {
                plant,
                start,
                objects,
            } if free(plant.objects()) => PlantSpec::PointMass {
                plant: plant.with_supports(supports()),
                start,
                objects,
            },
            PlantSpec::Urdf { arm, start } if free(arm.objects()) => PlantSpec::Urdf {
                arm: Box::new(arm.with_supports(supports())),
                start,
            },
            other => other,
        }
    }
}

/// A validated scenario.
#[derive(Clone)]
pub struct Scenario {
    /// The scenario's `name`.
    pub name: String,
    /// The optional free-text `description`.
    pub description: Option<String>,
    /// The file it came from (relative paths inside it are relative to its folder).
    pub path: PathBuf,
    /// The plant and its start.
    pub plant: PlantSpec,
    /// The validated noise model.
    pub noise: NoiseModel,
    /// Task duration `t_f` (s), a whole number of steps.
    pub duration: f64,
    /// Time step (s).
    pub dt: f64,
    /// The task's costs and hazards.
    pub costs: Costs,
    /// Controller settings (defaults where the file gives none).
    pub settings: Settings,
    /// Accepted input that deserves the user's attention (from the URDF loader).
    pub warnings: Vec<String>,
    /// The parts of the start each episode draws (see [`Scenario::episode_start`]).
    pub start_draw: StartDraw,
    /// The files it read besides itself (a URDF, its SRDF and meshes, an object's mesh),
    /// each once, in the order read: what a sharded study hashes beside the scenario's text.
    pub inputs: Vec<PathBuf>,
}

/// Work on a scenario's control problem that does not care which plant it is (see
/// [`Scenario::with_problem`]).
pub trait ProblemTask {
    /// What the work gives.
    type Output;
    /// Does the work on `problem`, the control problem of `scenario`.
    fn run<P: Plant>(self, scenario: &Scenario, problem: Problem<P>) -> Result<Self::Output>;
}

impl Scenario {
    /// The point-mass control problem of this scenario.
    pub fn point_mass_problem(&self) -> Result<Problem<PointMass>> {
        match &self.plant {
            PlantSpec::PointMass { plant, .. } => self.problem(plant.clone()),
            PlantSpec::Urdf { .. } => Err(Error::input(format!(
                "{}: this command needs a point-mass scenario; this one is a URDF arm",
                self.path.display()
            ))),
        }
    }

    /// The arm control problem of a URDF scenario.
    pub fn arm_problem(&self) -> Result<Problem<UrdfArm>> {
        match &self.plant {
            PlantSpec::Urdf { arm, .. } => self.problem((**arm).clone()),
            PlantSpec::PointMass { .. } => Err(Error::input(format!(
                "{}: not a URDF scenario",
                self.path.display()
            ))),
        }
    }

    /// Runs `task` on this scenario's control problem, whichever plant it has: the one place
    /// where a command picks the point mass or the arm.
    pub fn with_problem<T: ProblemTask>(&self, task: T) -> Result<T::Output> {
        match &self.plant {
            PlantSpec::PointMass { plant, .. } => task.run(self, self.problem(plant.clone())?),
            PlantSpec::Urdf { arm, .. } => task.run(self, self.problem((**arm).clone())?),
        }
    }

    fn problem<P: Plant>(&self, plant: P) -> Result<Problem<P>> {
        Problem::new(
            plant,
            self.noise.clone(),
            self.costs.clone(),
            self.dt,
            self.duration,
        )
    }

    /// The start state; `position` overrides a point mass's start position (an arm's start is
    /// its joint positions; see [`Scenario::is_point_mass`]).
    pub fn start_state(&self, position: Option<[f64; 3]>) -> PlantState {
        match &self.plant {
            PlantSpec::PointMass {
                plant,
                start,
                objects,
            } => plant.state_with(position.unwrap_or(*start), objects),
            PlantSpec::Urdf { start, .. } => start.clone(),
        }
    }

    /// Sets an arm's start joint positions by name (the others keep the scenario's); the
    /// arm stays at rest. An error for a point mass or a name that is not a joint.
    pub fn set_joint_start(&mut self, positions: &[(String, f64)]) -> Result<()> {
        let PlantSpec::Urdf { arm, start } = &mut self.plant else {
            return Err(Error::input(
                "--q sets an arm's joint positions; a point mass starts at --start X,Y,Z",
            ));
        };
        for (name, value) in positions {
            let i = arm.coordinate_index(name).ok_or_else(|| {
                Error::input(format!(
                    "--q: `{name}` is not a degree of freedom of {}; they are: {}",
                    arm.model().name,
                    arm.dof_names().join(", ")
                ))
            })?;
            start.q[i] = *value;
            start.v[i] = 0.0;
        }
        Ok(())
    }

    /// The start of episode `episode` under root seed `seed`: `base` with the scenario's
    /// random parts drawn (see [`StartDraw::draw`]); without random parts, `base`.
    pub fn episode_start(&self, base: &PlantState, seed: u64, episode: u64) -> Result<PlantState> {
        let PlantSpec::PointMass { plant, .. } = &self.plant else {
            return Ok(base.clone());
        };
        let radius = plant.solid().plan_radius();
        self.start_draw
            .draw(base, radius, plant.objects(), seed, episode)
            .map_err(|e| Error::input(format!("{}: {e}", self.path.display())))
    }

    /// Fixes the point mass's start at its scenario position or `--start` (no ring).
    pub fn pin_start(&mut self) {
        self.start_draw.pusher = None;
    }

    /// The point mass and its start position, or an error for an arm scenario.
    pub fn point_mass(&self) -> Result<(&PointMass, [f64; 3])> {
        match &self.plant {
            PlantSpec::PointMass { plant, start, .. } => Ok((plant, *start)),
            PlantSpec::Urdf { .. } => Err(Error::input(format!(
                "{}: this command needs a point-mass scenario; this one is a URDF arm",
                self.path.display()
            ))),
        }
    }

    /// The plant is a point mass (positions are [x, y, z]).
    pub fn is_point_mass(&self) -> bool {
        matches!(self.plant, PlantSpec::PointMass { .. })
    }

    /// Names of the actuated channels.
    pub fn channels(&self) -> Vec<String> {
        match &self.plant {
            PlantSpec::PointMass { plant, .. } => plant.channels().to_vec(),
            PlantSpec::Urdf { arm, .. } => arm.channels().to_vec(),
        }
    }
}

pub(super) struct Context<'a> {
    pub source: &'a str,
    pub path: &'a Path,
    /// Package folders given on the command line, searched before the scenario's own.
    pub package_paths: &'a [PathBuf],
    /// The files read besides the scenario (see [`Scenario::inputs`]).
    pub inputs: std::cell::RefCell<Vec<PathBuf>>,
}

impl Context<'_> {
    /// Records a file the scenario read (once).
    pub(super) fn read_input(&self, path: &Path) {
        let mut inputs = self.inputs.borrow_mut();
        if !inputs.iter().any(|p| p == path) {
            inputs.push(path.to_path_buf());
        }
    }

    fn line(&self, span: Range<usize>) -> usize {
        self.source[..span.start.min(self.source.len())]
            .matches('\n')
            .count()
            + 1
    }

    /// An error about `key` at `span`.
    pub(super) fn err(&self, span: Range<usize>, key: &str, msg: impl std::fmt::Display) -> Error {
        Error::input(format!(
            "{}:{}: `{key}`: {msg}",
            self.path.display(),
            self.line(span)
        ))
    }

    pub(super) fn positive(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(self.err(v.span(), key, format!("must be a positive number, got {x}")))
        }
    }

    pub(super) fn finite_vec(
        &self,
        v: &Spanned<Vec<f64>>,
        key: &str,
        len: usize,
    ) -> Result<Vec<f64>> {
        let xs = v.get_ref();
        if xs.len() != len {
            return Err(self.err(
                v.span(),
                key,
                format!("needs {len} values, got {}", xs.len()),
            ));
        }
        if xs.iter().any(|x| !x.is_finite()) {
            return Err(self.err(v.span(), key, "values must be finite"));
        }
        Ok(xs.clone())
    }

    /// A positive bound for each of `m` channels: one number for all, or a list of `m`.
    pub(super) fn positive_per_channel(
        &self,
        v: &Spanned<toml::Value>,
        key: &str,
        m: usize,
    ) -> Result<Vec<f64>> {
        let values: Vec<f64> = match v.get_ref().as_array() {
            Some(items) => {
                let xs: Option<Vec<f64>> = items.iter().map(toml_number).collect();
                let Some(xs) = xs else {
                    return Err(self.err(v.span(), key, "must be a number or a list of numbers"));
                };
                if xs.len() != m {
                    return Err(self.err(
                        v.span(),
                        key,
                        format!("has {} values but there are {m} actuated axes", xs.len()),
                    ));
                }
                xs
            }
            None => match toml_number(v.get_ref()) {
                Some(x) => vec![x; m],
                None => {
                    return Err(self.err(v.span(), key, "must be a number or a list of numbers"));
                }
            },
        };
        match values.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
            Some(x) => Err(self.err(v.span(), key, format!("must be positive numbers, got {x}"))),
            None => Ok(values),
        }
    }

    /// One of a fixed set of names (`default` when the key is absent); anything else is an
    /// error naming `what` and the names accepted.
    pub(super) fn one_of<T: Copy>(
        &self,
        v: Option<&Spanned<String>>,
        key: &str,
        what: &str,
        choices: &[(&str, T)],
        default: T,
    ) -> Result<T> {
        let Some(v) = v else { return Ok(default) };
        if let Some((_, t)) = choices.iter().find(|(name, _)| name == v.get_ref()) {
            return Ok(*t);
        }
        let names: Vec<String> = choices.iter().map(|(n, _)| format!("\"{n}\"")).collect();
        let expected = match names.split_last() {
            Some((last, [])) => last.clone(),
            Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
            None => String::new(),
        };
        Err(self.err(
            v.span(),
            key,
            format!("unknown {what} \"{}\": expected {expected}", v.get_ref()),
        ))
    }

    /// A cost's `weight`: >= 0, default 1.
    pub(super) fn cost_weight(&self, raw: &RawCost, key: &str) -> Result<f64> {
        match &raw.weight {
            Some(w) => self.non_negative(w, &format!("{key}.weight")),
            None => Ok(1.0),
        }
    }

    pub(super) fn non_negative(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = *v.get_ref();
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(self.err(v.span(), key, format!("must be >= 0, got {x}")))
        }
    }

    pub(super) fn vec3(&self, v: &Spanned<Vec<f64>>, key: &str) -> Result<[f64; 3]> {
        let xs = self.finite_vec(v, key, 3)?;
        Ok([xs[0], xs[1], xs[2]])
    }

    pub fn scenario(&self, raw: RawScenario) -> Result<Scenario> {
        let plant_span = raw.plant.span();
        let task = raw.task.into_inner();
        let raw_plant = raw.plant.into_inner();
        let mut warnings = Vec::new();
        let mut start_draw = StartDraw::default();
        let mut object_goal = None;
        let (plant, terminal, reach, running) = if raw_plant.kind.get_ref() == "urdf" {
            let (arm, start, reach, w) = self.urdf_plant(
                raw_plant,
                plant_span,
                task.terminal_cost.as_ref(),
                &task.running_cost,
                !raw.object.is_empty(),
            )?;
            warnings = w;
            let (objects, places) = self.objects(&raw.object)?;
            let poses = places
                .iter()
                .zip(&raw.object)
                .map(|(p, o)| match p {
                    Place::At(pose) => Ok(*pose),
                    Place::Ring(_) => Err(self.err(
                        o.span(),
                        "object.start",
                        "an arm's objects start at [x, y] or [x, y, yaw]: random starts on a \
                         ring are drawn for a point mass and its objects",
                    )),
                })
                .collect::<Result<Vec<_>>>()?;
            let arm = match raw.object.first() {
                Some(o) => Box::new(
                    arm.with_objects(objects)
                        .map_err(|e| self.err(o.span(), "object", e))?,
                ),
                None => arm,
            };
            let start = arm.state_with(&start, &poses);
            let terminal = match (&task.terminal_cost, &reach) {
                (Some(c), None) => Some(self.end_cost(c, &*arm, &mut object_goal)?),
                _ => None,
            };
            let running = self.running_costs(&task.running_cost, &*arm, &mut object_goal)?;
            (PlantSpec::Urdf { arm, start }, terminal, reach, running)
        } else {
            let (plant, start) = self.point_mass(&raw_plant, plant_span)?;
            let plant = self.pusher(&raw_plant, plant)?;
            let (objects, places) = self.objects(&raw.object)?;
            let plant = plant
                .with_objects(objects)
                .map_err(|e| self.err(raw.object[0].span(), "object", e))?;
            start_draw = StartDraw {
                pusher: start.ring(),
                objects: places.iter().map(Place::ring).collect(),
            };
            let terminal = task
                .terminal_cost
                .as_ref()
                .map(|c| self.end_cost(c, &plant, &mut object_goal))
                .transpose()?;
            let running = self.running_costs(&task.running_cost, &plant, &mut object_goal)?;
            let objects = places.iter().map(Place::nominal).collect();
            let start = start.nominal();
            (
                PlantSpec::PointMass {
                    plant,
                    start,
                    objects,
                },
                terminal,
                None,
                running,
            )
        };
        let channels = match &plant {
            PlantSpec::PointMass { plant, .. } => plant.channels().len(),
            PlantSpec::Urdf { arm, .. } => arm.channels().len(),
        };
        let duration = self.positive(&task.duration, "task.duration")?;
        let dt = self.positive(&task.dt, "task.dt")?;
        let steps = duration / dt;
        if dt > duration || (steps - steps.round()).abs() > 1e-6 * steps.max(1.0) {
            return Err(self.err(
                task.dt.span(),
                "task.dt",
                format!("task.duration = {duration} must be a whole number of steps of dt = {dt}"),
            ));
        }
        let noise = self.noise(raw.noise.into_inner(), channels, &plant, dt)?;
        let default_clearance = default_clearance(&plant, !raw.object.is_empty());
        let killing = raw
            .obstacle
            .iter()
            .map(|o| {
                if let Some(rate) = &o.get_ref().rate {
                    return Err(self.err(
                        rate.span(),
                        "obstacle.rate",
                        "an obstacle is a killing set; a finite `rate` belongs in [[potential]]",
                    ));
                }
                let region = self.region(o.get_ref(), "obstacle")?;
                let clearance = match &o.get_ref().clearance {
                    Some(c) => self.non_negative(c, "obstacle.clearance")?,
                    None => default_clearance,
                };
                if clearance > GEOMETRY_LIMIT {
                    let span = o.get_ref().clearance.as_ref().map_or(0..0, |c| c.span());
                    return Err(self.err(
                        span,
                        "obstacle.clearance",
                        format!("must be at most {GEOMETRY_LIMIT:e} m"),
                    ));
                }
                let grown = region.grown(clearance).unwrap_or_else(|| region.clone());
                Ok((grown, region))
            })
            .collect::<Result<Vec<_>>>()?;
        let cleared = raw.obstacle.iter().any(|o| {
            o.get_ref()
                .clearance
                .as_ref()
                .map_or(default_clearance, |c| *c.get_ref())
                > 0.0
        });
        let (killing, obstacles): (Vec<Region>, Vec<Region>) = killing.into_iter().unzip();
        // Free objects rest on the obstacles as they are drawn (not grown by a clearance).
        if let Some(o) = raw.object.iter().find(|o| {
            o.get_ref()
                .motion
                .as_ref()
                .is_some_and(|m| m.get_ref() == "free")
        }) && obstacles.is_empty()
        {
            return Err(self.err(
                o.span(),
                "object.motion",
                "a free object falls under gravity onto the [[obstacle]]s (its table or floor); \
                 this scenario has none: add one, or make the object planar",
            ));
        }
        let plant = plant.with_supports(&obstacles);
        let contact = cleared.then_some(obstacles);
        let potentials = raw
            .potential
            .iter()
            .map(|p| {
                if let Some(c) = &p.get_ref().clearance {
                    return Err(self.err(
                        c.span(),
                        "potential.clearance",
                        "applies only to an [[obstacle]] (a killing set rollouts keep clear of)",
                    ));
                }
                let region = self.region(p.get_ref(), "potential")?;
                let rate = p.get_ref().rate.as_ref().ok_or_else(|| {
                    self.err(
                        p.span(),
                        "potential.rate",
                        "is required (cost per second inside)",
                    )
                })?;
                let r = *rate.get_ref();
                if !(r.is_finite() && r >= 0.0) {
                    return Err(self.err(
                        rate.span(),
                        "potential.rate",
                        format!("must be >= 0, got {r}"),
                    ));
                }
                Ok((region, r))
            })
            .collect::<Result<Vec<_>>>()?;
        let settings = self.controller(raw.controller.as_ref(), dt)?;
        warnings.extend(disagreeing_goals(&running, object_goal.as_ref()));
        Ok(Scenario {
            name: raw.name.into_inner(),
            description: raw.description,
            path: self.path.to_path_buf(),
            plant,
            noise,
            duration,
            dt,
            costs: Costs {
                terminal,
                reach,
                running,
                hazards: Hazards {
                    killing,
                    potentials,
                    contact,
                },
                object_goal,
            },
            settings,
            warnings,
            start_draw,
            inputs: self.inputs.take(),
        })
    }

    fn point_mass(&self, raw: &RawPlant, span: Range<usize>) -> Result<(PointMass, Place)> {
        let kind = raw.kind.get_ref().as_str();
        match kind {
            "point_mass" => {}
            other => {
                return Err(self.err(
                    raw.kind.span(),
                    "plant.type",
                    format!("unknown plant type \"{other}\": expected \"point_mass\" or \"urdf\""),
                ));
            }
        }
        for (key, present) in [
            ("plant.urdf", raw.urdf.as_ref().map(|v| v.span())),
            (
                "plant.package_paths",
                raw.package_paths.as_ref().map(|v| v.span()),
            ),
            (
                "plant.fixed_base",
                raw.fixed_base.as_ref().map(|v| v.span()),
            ),
            ("plant.gravity", raw.gravity.as_ref().map(|v| v.span())),
            (
                "plant.gravity_compensation",
                raw.gravity_compensation.as_ref().map(|v| v.span()),
            ),
            (
                "plant.self_collision",
                raw.self_collision.as_ref().map(|v| v.span()),
            ),
            ("plant.dynamics", raw.dynamics.as_ref().map(|v| v.span())),
            ("plant.simulator", raw.simulator.as_ref().map(|v| v.span())),
            (
                "plant.self_collision_ignore",
                raw.self_collision_ignore.as_ref().map(|v| v.span()),
            ),
            (
                "plant.joint_limits",
                raw.joint_limits.as_ref().map(|v| v.span()),
            ),
            ("plant.srdf", raw.srdf.as_ref().map(|v| v.span())),
            ("plant.locked", raw.locked.as_ref().map(|v| v.span())),
            (
                "plant.hull_vertices",
                raw.hull_vertices.as_ref().map(|v| v.span()),
            ),
        ] {
            if let Some(s) = present {
                return Err(self.err(s, key, "applies only to type = \"urdf\""));
            }
        }
        let radius = match &raw.radius {
            Some(r) => self.positive(r, "plant.radius")?,
            None => return Err(self.err(span, "plant.radius", "is required for a point mass")),
        };
        let mass = match &raw.mass {
            Some(m) => self.positive(m, "plant.mass")?,
            None => 1.0,
        };
        let control = self.one_of(
            raw.control.as_ref(),
            "plant.control",
            "control",
            &[
                ("velocity", ControlMode::Velocity),
                ("force", ControlMode::Force),
            ],
            ControlMode::Velocity,
        )?;
        let actuated = match &raw.actuated {
            None => vec![0, 1, 2],
            Some(a) => {
                let mut axes = Vec::new();
                for name in a.get_ref() {
                    let Some(i) = AXES.iter().position(|x| x == name) else {
                        return Err(self.err(
                            a.span(),
                            "plant.actuated",
                            format!("unknown axis \"{name}\": expected \"x\", \"y\" or \"z\""),
                        ));
                    };
                    if axes.contains(&i) {
                        return Err(self.err(
                            a.span(),
                            "plant.actuated",
                            format!("axis \"{name}\" is listed twice"),
                        ));
                    }
                    axes.push(i);
                }
                if axes.is_empty() {
                    return Err(self.err(a.span(), "plant.actuated", "needs at least one axis"));
                }
                axes
            }
        };
        let drift = match &raw.drift {
            Some(d) => self.vec3(d, "plant.drift")?,
            None => [0.0; 3],
        };
        let start = match &raw.start {
            None => Place::At([0.0; 3]),
            Some(s) => self.place(s, "plant.start", "point mass")?,
        };
        let m = actuated.len();
        let (wanted, other) = match control {
            ControlMode::Force => (
                ("plant.max_force", &raw.max_force),
                ("plant.max_speed", &raw.max_speed),
            ),
            ControlMode::Velocity => (
                ("plant.max_speed", &raw.max_speed),
                ("plant.max_force", &raw.max_force),
            ),
        };
        if let (key, Some(v)) = other {
            let mode = match control {
                ControlMode::Force => "force",
                ControlMode::Velocity => "velocity",
            };
            return Err(self.err(
                v.span(),
                key,
                format!("does not apply to control = \"{mode}\" (give {})", wanted.0),
            ));
        }
        let limits = match wanted.1 {
            Some(v) => self.positive_per_channel(v, wanted.0, m)?,
            None => Vec::new(),
        };
        let plant = PointMass::new(radius, mass, control, actuated, drift)
            .and_then(|p| p.with_input_limits(limits))
            .map_err(|e| self.err(span, "plant", e))?;
        Ok((plant, start))
    }

    /// The noise model and the true plant's share of it (`noise.plant`).
    fn noise(&self, raw: RawNoise, m: usize, plant: &PlantSpec, dt: f64) -> Result<NoiseModel> {
        let model = self.noise_model(&raw, m, plant, dt)?;
        match &raw.plant {
            None => Ok(model),
            Some(share) => model.with_plant_share(*share.get_ref()).map_err(|_| {
                self.err(
                    share.span(),
                    "noise.plant",
                    format!(
                        "is the true plant's noise as a share of nu, from 0 (deterministic) to 1 \
                         (the model's noise), got {}",
                        share.get_ref()
                    ),
                )
            }),
        }
    }

    /// `nu` (scalar, per-channel list, matrix or `{ acceleration = s }`) and `lambda` or `R`.
    fn noise_model(
        &self,
        raw: &RawNoise,
        m: usize,
        plant: &PlantSpec,
        dt: f64,
    ) -> Result<NoiseModel> {
        let nu = match raw.nu.get_ref().as_table() {
            Some(table) => self.acceleration_noise(&raw.nu, table, plant, dt)?,
            None => self.channel_matrix(&raw.nu, "noise.nu", m)?,
        };
        match (&raw.lambda, &raw.r) {
            (Some(l), None) => {
                let lambda = self.positive(l, "noise.lambda")?;
                NoiseModel::new(nu, lambda).map_err(|e| self.err(raw.nu.span(), "noise.nu", e))
            }
            (None, Some(r)) => {
                let rm = self.channel_matrix(r, "noise.R", m)?;
                NoiseModel::from_control_weight(nu, rm)
                    .map_err(|e| self.err(r.span(), "noise.R", e))
            }
            (Some(l), Some(r)) => {
                let lambda = self.positive(l, "noise.lambda")?;
                let rm = self.channel_matrix(r, "noise.R", m)?;
                let model = NoiseModel::from_control_weight(nu, rm)
                    .map_err(|e| self.err(r.span(), "noise.R", e))?;
                if (model.lambda() - lambda).abs() > 1e-9 * lambda {
                    return Err(self.err(
                        l.span(),
                        "noise.lambda",
                        format!(
                            "the noise condition R nu = lambda I gives lambda = {} for the R and nu \
                             given, not {lambda}: give one of `lambda` and `R`",
                            model.lambda()
                        ),
                    ));
                }
                Ok(model)
            }
            (None, None) => Err(self.err(
                raw.nu.span(),
                "noise.lambda",
                "give `lambda` (or `R` with R nu = lambda I)",
            )),
        }
    }

    /// `nu = { acceleration = s }`: the input noise whose accelerations at the start have
    /// variance `s` on every coordinate ([`crate::plant::acceleration_noise`]).
    fn acceleration_noise(
        &self,
        v: &Spanned<toml::Value>,
        table: &toml::Table,
        plant: &PlantSpec,
        dt: f64,
    ) -> Result<DMatrix<f64>> {
        let bad = |msg: String| self.err(v.span(), "noise.nu", msg);
        let variance = match (table.len(), table.get("acceleration").and_then(toml_number)) {
            (1, Some(s)) if s.is_finite() && s > 0.0 => s,
            _ => {
                return Err(bad(
                    "a table here is `{ acceleration = s }`: the variance s > 0 of the noise on \
                     every acceleration at the start"
                        .into(),
                ));
            }
        };
        let (nu, first_order) = match plant {
            PlantSpec::PointMass {
                plant,
                start,
                objects,
            } => (
                crate::plant::acceleration_noise(
                    plant,
                    &plant.state_with(*start, objects),
                    dt,
                    variance,
                ),
                plant.first_order(),
            ),
            PlantSpec::Urdf { arm, start } => (
                crate::plant::acceleration_noise(&**arm, start, dt, variance),
                arm.first_order(),
            ),
        };
        nu.ok_or_else(|| {
            bad(if first_order {
                "`{ acceleration = s }` is for plants driven by forces, torques or \
                 accelerations; this plant's input is a velocity: give nu in its units"
                    .into()
            } else {
                "some input moves no coordinate at the start (the response to it is singular): \
                 give nu as a number, a list or a matrix"
                    .into()
            })
        })
    }

    /// A scalar (times the identity), a list (diagonal) or a full `m x m` matrix.
    fn channel_matrix(
        &self,
        v: &Spanned<toml::Value>,
        key: &str,
        m: usize,
    ) -> Result<DMatrix<f64>> {
        let bad = |msg: String| self.err(v.span(), key, msg);
        let positive_diag = |d: &[f64]| -> Result<()> {
            match d.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                Some(x) => Err(bad(format!("variances must be positive numbers, got {x}"))),
                None => Ok(()),
            }
        };
        if let Some(x) = toml_number(v.get_ref()) {
            positive_diag(&[x])?;
            return Ok(DMatrix::identity(m, m) * x);
        }
        let Some(items) = v.get_ref().as_array() else {
            return Err(bad(
                "must be a number, a list or a matrix (a list of lists)".into(),
            ));
        };
        if items.iter().all(|i| toml_number(i).is_some()) {
            let d: Vec<f64> = items.iter().filter_map(toml_number).collect();
            if d.len() != m {
                return Err(bad(format!(
                    "has {} values but there are {m} actuated channels",
                    d.len()
                )));
            }
            positive_diag(&d)?;
            return Ok(DMatrix::from_diagonal(&nalgebra::DVector::from_vec(d)));
        }
        let rows: Option<Vec<Vec<f64>>> = items
            .iter()
            .map(|r| {
                r.as_array()
                    .map(|c| c.iter().map(toml_number).collect::<Option<Vec<_>>>())
            })
            .map(|r| r.flatten())
            .collect();
        match rows {
            Some(rows) if rows.len() == m && rows.iter().all(|r| r.len() == m) => {
                let flat: Vec<f64> = rows.into_iter().flatten().collect();
                if flat.iter().any(|x| !x.is_finite()) {
                    return Err(bad("entries must be finite".into()));
                }
                Ok(DMatrix::from_row_slice(m, m, &flat))
            }
            _ => Err(bad(format!(
                "a matrix here must be {m}x{m} numbers (one row per actuated channel)"
            ))),
        }
    }

    pub(super) fn cost<P: Plant>(
        &self,
        c: &Spanned<RawCost>,
        plant: &P,
        key: &str,
    ) -> Result<QuadraticCost> {
        let raw = c.get_ref();
        match raw.kind.get_ref().as_str() {
            "quadratic" => {}
            "reach" if key == "task.terminal_cost" => {
                return Err(self.err(raw.kind.span(), key, "a `reach` cost needs a URDF plant"));
            }
            "reach" => {
                return Err(self.err(raw.kind.span(), key, "`reach` is an end cost only"));
            }
            "behind" if key == "task.terminal_cost" => {
                return Err(self.err(raw.kind.span(), key, "`behind` is a running cost only"));
            }
            kind @ ("object" | "behind") => {
                return Err(self.err(
                    raw.kind.span(),
                    key,
                    format!("an `{kind}` cost is a running cost or an end cost of its own"),
                ));
            }
            other => {
                return Err(self.err(
                    raw.kind.span(),
                    key,
                    format!("unknown cost type \"{other}\": expected \"quadratic\", \"reach\", \"object\" or \
                         \"behind\""),
                ));
            }
        }
        if let Some(link) = &raw.link {
            return Err(self.err(link.span(), key, "`link` belongs to a `reach` cost"));
        }
        if let Some(o) = &raw.orientation {
            return Err(self.err(o.span(), key, "`orientation` belongs to a `reach` cost"));
        }
        if let Some(o) = &raw.orientation_weight {
            return Err(self.err(
                o.span(),
                key,
                "`orientation_weight` belongs to a `reach` cost",
            ));
        }
        self.only(c, key, &["type", "axes", "target", "weight"])?;
        let Some(axes) = &raw.axes else {
            return Err(self.err(c.span(), key, "a quadratic cost needs `axes`"));
        };
        let mut indices = Vec::new();
        for name in axes.get_ref() {
            match plant.coordinate_index(name) {
                Some(i) if !indices.contains(&i) => indices.push(i),
                Some(_) => {
                    return Err(self.err(
                        axes.span(),
                        key,
                        format!("axis \"{name}\" is listed twice"),
                    ));
                }
                None => {
                    return Err(self.err(
                        axes.span(),
                        key,
                        format!(
                            "unknown axis \"{name}\": expected one of {:?}",
                            plant.coordinate_names()
                        ),
                    ));
                }
            }
        }
        let target = match &raw.target {
            Some(t) => self.finite_vec(t, &format!("{key}.target"), indices.len())?,
            None => vec![0.0; indices.len()],
        };
        let weight = self.cost_weight(raw, key)?;
        Ok(QuadraticCost {
            indices,
            target,
            weight,
        })
    }

    fn region(&self, raw: &RawShape, key: &str) -> Result<Region> {
        let within = |v: &[f64], span: Range<usize>, field: &str| -> Result<()> {
            if v.iter().all(|x| x.abs() <= GEOMETRY_LIMIT) {
                return Ok(());
            }
            Err(self.err(
                span,
                &format!("{key}.{field}"),
                format!(
                    "must be within +-{GEOMETRY_LIMIT:e} m: Rapier and parry compute in f32 \
                     (a wall of half extent 1e6 is already an endless one)"
                ),
            ))
        };
        let center = self.vec3(&raw.center, &format!("{key}.center"))?;
        within(&center, raw.center.span(), "center")?;
        let forbid = |present: Option<Range<usize>>, field: &str, shape: &str| -> Result<()> {
            match present {
                Some(s) => Err(self.err(
                    s,
                    &format!("{key}.{field}"),
                    format!("does not apply to a {shape}"),
                )),
                None => Ok(()),
            }
        };
        let need = |v: &Option<Spanned<f64>>, field: &str| -> Result<f64> {
            match v {
                Some(x) => {
                    let value = self.positive(x, &format!("{key}.{field}"))?;
                    within(&[value], x.span(), field)?;
                    Ok(value)
                }
                None => Err(self.err(
                    raw.shape.span(),
                    &format!("{key}.{field}"),
                    "is required for this shape",
                )),
            }
        };
        let shape = match raw.shape.get_ref().as_str() {
            "box" => {
                forbid(raw.radius.as_ref().map(|v| v.span()), "radius", "box")?;
                forbid(
                    raw.half_height.as_ref().map(|v| v.span()),
                    "half_height",
                    "box",
                )?;
                forbid(raw.axis.as_ref().map(|v| v.span()), "axis", "box")?;
                let Some(he) = &raw.half_extents else {
                    return Err(self.err(
                        raw.shape.span(),
                        &format!("{key}.half_extents"),
                        "is required for a box",
                    ));
                };
                let h = self.vec3(he, &format!("{key}.half_extents"))?;
                within(&h, he.span(), "half_extents")?;
                if h.iter().any(|x| *x <= 0.0) {
                    return Err(self.err(
                        he.span(),
                        &format!("{key}.half_extents"),
                        "must all be > 0",
                    ));
                }
                Region::cuboid(center, h)
            }
            "ball" => {
                forbid(
                    raw.half_extents.as_ref().map(|v| v.span()),
                    "half_extents",
                    "ball",
                )?;
                forbid(
                    raw.half_height.as_ref().map(|v| v.span()),
                    "half_height",
                    "ball",
                )?;
                forbid(raw.axis.as_ref().map(|v| v.span()), "axis", "ball")?;
                Region::ball(center, need(&raw.radius, "radius")?)
            }
            "capsule" => {
                forbid(
                    raw.half_extents.as_ref().map(|v| v.span()),
                    "half_extents",
                    "capsule",
                )?;
                let hh = need(&raw.half_height, "half_height")?;
                let r = need(&raw.radius, "radius")?;
                let axis = raw
                    .axis
                    .as_ref()
                    .map(|a| a.get_ref().as_str())
                    .unwrap_or("z");
                match axis {
                    "x" => Region::capsule(center, hh, r, 0),
                    "y" => Region::capsule(center, hh, r, 1),
                    "z" => Region::capsule(center, hh, r, 2),
                    other => {
                        let span = raw
                            .axis
                            .as_ref()
                            .map(|a| a.span())
                            .unwrap_or(raw.shape.span());
                        return Err(self.err(
                            span,
                            &format!("{key}.axis"),
                            format!("unknown axis \"{other}\": expected \"x\", \"y\" or \"z\""),
                        ));
                    }
                }
            }
            other => {
                return Err(self.err(
                    raw.shape.span(),
                    &format!("{key}.shape"),
                    format!("unknown shape \"{other}\": expected \"box\", \"ball\" or \"capsule\""),
                ));
            }
        };
        Ok(shape)
    }

    fn controller(&self, raw: Option<&Spanned<RawController>>, dt: f64) -> Result<Settings> {
        let mut settings = Settings::default();
        let Some(raw) = raw else { return Ok(settings) };
        let raw = raw.get_ref();
        if let Some(s) = &raw.samples {
            let n = *s.get_ref();
            if n < 1 {
                return Err(self.err(
                    s.span(),
                    "controller.samples",
                    format!("must be at least 1, got {n}"),
                ));
            }
            settings.samples = n as usize;
        }
        if let Some(s) = &raw.sampler {
            settings.sampler = SamplerKind::parse(s.get_ref())
                .map_err(|e| self.err(s.span(), "controller.sampler", e))?;
        }
        if let Some(h) = &raw.horizon {
            let x = self.positive(h, "controller.horizon")?;
            if x < dt {
                return Err(self.err(
                    h.span(),
                    "controller.horizon",
                    format!("must be at least dt = {dt}"),
                ));
            }
            settings.horizon = Some(x);
        }
        if let Some(w) = &raw.control_window {
            let x = self.positive(w, "controller.control_window")?;
            let steps = (x / dt).round();
            if steps < 1.0 || (x / dt - steps).abs() > 1e-6 * steps {
                return Err(self.err(
                    w.span(),
                    "controller.control_window",
                    format!("must be a whole number of steps of dt = {dt}, got {x}"),
                ));
            }
            settings.window = Some(steps as usize);
        }
        if let Some(t) = &raw.target_ess {
            let x = *t.get_ref();
            if !(x > 0.0 && x <= 1.0) {
                return Err(self.err(
                    t.span(),
                    "controller.target_ess",
                    format!("must be a fraction of the samples in (0, 1], got {x}"),
                ));
            }
            settings.adaptive.target_ess = x;
        }
        if let Some(i) = &raw.iterations {
            let x = *i.get_ref();
            if !(1..=1000).contains(&x) {
                return Err(self.err(
                    i.span(),
                    "controller.iterations",
                    format!("must be between 1 and 1000 draws per step, got {x}"),
                ));
            }
            settings.adaptive.iterations = x as usize;
        }
        if let Some(d) = &raw.deadline_ms {
            settings.deadline_ms = Some(self.positive(d, "controller.deadline_ms")?);
        }
        if let Some(w) = &raw.warmup_ms {
            settings.warmup_ms = self.non_negative(w, "controller.warmup_ms")?;
        }
        if let Some(s) = &raw.seed {
            let x = *s.get_ref();
            if x < 0 {
                return Err(self.err(
                    s.span(),
                    "controller.seed",
                    format!("must be >= 0, got {x}"),
                ));
            }
            settings.seed = x as u64;
        }
        Ok(settings)
    }
}

pub(super) fn toml_number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}
