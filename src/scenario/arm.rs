//! The `type = "urdf"` plant of a scenario: the robot file, how it is driven, its start and
//! the reach end cost (which decides the task frame the arm reports).

use super::schema::{RawCost, RawPlant};
use super::validate::Context;
use crate::cost::{OrientationGoal, ReachCost};
use crate::error::Result;
use crate::plant::{
    ArmControl, ArmDynamics, ArmOptions, DEFAULT_HULL_VERTICES, LimitHandling, PlantState, UrdfArm,
    hull,
};
use crate::urdf::srdf::Srdf;
use crate::urdf::{PackagePaths, RobotModel};
use std::ops::Range;
use toml::Spanned;

/// A validated arm plant: the arm, its start, the reach cost (if the end cost is one) and the
/// loader's warnings.
pub(super) type ArmPlant = (Box<UrdfArm>, PlantState, Option<ReachCost>, Vec<String>);

impl Context<'_> {
    /// Validates a `type = "urdf"` plant against the task's end cost.
    pub(super) fn urdf_plant(
        &self,
        raw: RawPlant,
        span: Range<usize>,
        terminal: Option<&Spanned<RawCost>>,
        running: &[Spanned<RawCost>],
        pushes: bool,
    ) -> Result<ArmPlant> {
        for (key, present) in [
            ("plant.radius", raw.radius.as_ref().map(|v| v.span())),
            ("plant.mass", raw.mass.as_ref().map(|v| v.span())),
            ("plant.drift", raw.drift.as_ref().map(|v| v.span())),
            (
                "plant.half_height",
                raw.half_height.as_ref().map(|v| v.span()),
            ),
            ("plant.friction", raw.friction.as_ref().map(|v| v.span())),
            (
                "plant.restitution",
                raw.restitution.as_ref().map(|v| v.span()),
            ),
            ("plant.damping", raw.damping.as_ref().map(|v| v.span())),
            ("plant.max_force", raw.max_force.as_ref().map(|v| v.span())),
            ("plant.max_speed", raw.max_speed.as_ref().map(|v| v.span())),
        ] {
            if let Some(s) = present {
                return Err(self.err(
                    s,
                    key,
                    "applies only to type = \"point_mass\" (an arm's drives saturate at its \
                     URDF's effort or velocity limits)",
                ));
            }
        }
        let base = self.path.parent().unwrap_or(std::path::Path::new("."));
        let Some(urdf) = &raw.urdf else {
            return Err(self.err(span, "plant.urdf", "is required: the robot's .urdf file"));
        };
        let urdf_path = base.join(urdf.get_ref());
        let mut explicit: Vec<std::path::PathBuf> = self.package_paths.to_vec();
        if let Some(p) = &raw.package_paths {
            explicit.extend(p.get_ref().iter().map(|d| base.join(d)));
        }
        let model = RobotModel::load(&urdf_path, &PackagePaths::with_environment(explicit))
            .map_err(|e| self.err(urdf.span(), "plant.urdf", e))?;
        let mut warnings = model.warnings.clone();
        let srdf = self.srdf(raw.srdf.as_ref(), base, &urdf_path)?;
        self.read_input(&urdf_path);
        if let Some(s) = &srdf {
            self.read_input(&s.path);
        }
        for link in &model.robot.links {
            let visual = link.visual.iter().map(|v| &v.geometry);
            for geometry in visual.chain(link.collision.iter().map(|c| &c.geometry)) {
                if let rapier3d_urdf::urdf_rs::Geometry::Mesh { filename, .. } = geometry {
                    self.read_input(std::path::Path::new(filename));
                }
            }
        }

        let control = self.one_of(
            raw.control.as_ref(),
            "plant.control",
            "control",
            &ArmControl::NAMED,
            ArmControl::Torque,
        )?;
        if let Some(f) = &raw.fixed_base
            && !*f.get_ref()
        {
            return Err(self.err(
                f.span(),
                "plant.fixed_base",
                "floating bases are not supported: the URDF's root link is fixed to the world",
            ));
        }
        let gravity = match &raw.gravity {
            Some(g) => self.vec3(g, "plant.gravity")?,
            None => [0.0, 0.0, -9.81],
        };
        let dynamics = self.one_of(
            raw.dynamics.as_ref(),
            "plant.dynamics",
            "value",
            &ArmDynamics::NAMED,
            // An arm that pushes objects feels them through Rapier's pipeline alone.
            if pushes {
                ArmDynamics::Rapier
            } else {
                ArmDynamics::JointSpace
            },
        )?;
        let simulator = self.one_of(
            raw.simulator.as_ref(),
            "plant.simulator",
            "value",
            &ArmDynamics::NAMED,
            ArmDynamics::Rapier,
        )?;
        if let Some(s) = &raw.simulator
            && control != ArmControl::Torque
        {
            return Err(self.err(
                s.span(),
                "plant.simulator",
                "applies only to control = \"torque\": a velocity- or acceleration-driven \
                 arm follows its commands, in its rollouts as in its true plant",
            ));
        }
        let self_collision = self.one_of(
            raw.self_collision.as_ref(),
            "plant.self_collision",
            "value",
            &[("kill", true), ("ignore", false)],
            true,
        )?;
        let limits = match &raw.joint_limits {
            None => LimitHandling::Kill,
            Some(v) => match v.get_ref() {
                toml::Value::String(s) if s == "kill" => LimitHandling::Kill,
                toml::Value::String(s) if s == "ignore" => LimitHandling::Ignore,
                toml::Value::Table(t) if t.len() == 1 && t.contains_key("potential") => {
                    match t["potential"]
                        .as_float()
                        .or(t["potential"].as_integer().map(|i| i as f64))
                    {
                        Some(r) if r.is_finite() && r >= 0.0 => LimitHandling::Potential(r),
                        _ => {
                            return Err(self.err(
                                v.span(),
                                "plant.joint_limits.potential",
                                "must be a rate >= 0 (cost per second per joint outside its range)",
                            ));
                        }
                    }
                }
                _ => {
                    return Err(self.err(
                        v.span(),
                        "plant.joint_limits",
                        "expected \"kill\", \"ignore\" or { potential = RATE }",
                    ));
                }
            },
        };

        let hull_vertices = match &raw.hull_vertices {
            None => Some(DEFAULT_HULL_VERTICES),
            Some(v) => match v.get_ref() {
                toml::Value::String(s) if s == "all" => None,
                toml::Value::Integer(n) if *n >= hull::MIN_VERTICES as i64 => Some(*n as usize),
                _ => {
                    return Err(self.err(
                        v.span(),
                        "plant.hull_vertices",
                        format!(
                            "expected a vertex budget of at least {} or \"all\" (hulls kept whole)",
                            hull::MIN_VERTICES
                        ),
                    ));
                }
            },
        };
        let mut self_collision_ignore = Vec::new();
        if let Some(pairs) = &raw.self_collision_ignore {
            for pair in pairs.get_ref() {
                match pair.as_slice() {
                    [a, b] => self_collision_ignore.push((a.clone(), b.clone())),
                    _ => {
                        return Err(self.err(
                            pairs.span(),
                            "plant.self_collision_ignore",
                            "expected pairs of link names: [[\"link5\", \"link7\"], ...]",
                        ));
                    }
                }
            }
        }
        if let Some(srdf) = &srdf {
            let (pairs, skipped) = srdf.pairs_for(&model);
            self_collision_ignore.extend(pairs);
            warnings.extend(srdf.warnings.iter().cloned());
            warnings.extend(skipped);
        }
        let reach = match terminal {
            Some(c) if c.get_ref().kind.get_ref() == "reach" => Some(self.reach(c, &model)?),
            _ => None,
        };
        let options = ArmOptions {
            control,
            actuated: raw.actuated.as_ref().map(|a| a.get_ref().clone()),
            locked: raw
                .locked
                .as_ref()
                .map_or_else(Vec::new, |l| l.get_ref().clone()),
            gravity,
            gravity_compensation: raw
                .gravity_compensation
                .as_ref()
                .is_some_and(|g| *g.get_ref()),
            self_collision,
            self_collision_ignore,
            limits,
            dynamics,
            simulator,
            hull_vertices,
            // The reach's link first (its cost reads frame 0), then the pushers' links.
            frames: {
                let mut frames: Vec<String> = reach.iter().map(|r| r.link.clone()).collect();
                let pushers = running
                    .iter()
                    .filter(|c| c.get_ref().kind.get_ref() == "behind")
                    .filter_map(|c| c.get_ref().link.as_ref());
                for link in pushers {
                    if !frames.contains(link.get_ref()) {
                        frames.push(link.get_ref().clone());
                    }
                }
                frames
            },
            ..ArmOptions::default()
        };
        let arm = UrdfArm::new(model, options).map_err(|e| self.err(span.clone(), "plant", e))?;
        if crate::plant::Plant::channels(&arm).is_empty() {
            return Err(self.err(
                span.clone(),
                "plant.actuated",
                "the robot has no moving joint",
            ));
        }

        let start = match &raw.start {
            None => arm.state_at(&[])?,
            Some(s) if s.get_ref().is_str() => {
                let name = s.get_ref().as_str().unwrap_or_default();
                let Some(srdf) = &srdf else {
                    return Err(self.err(
                        s.span(),
                        "plant.start",
                        format!(
                            "`{name}` names an SRDF group state, and the robot has no SRDF \
                             (set plant.srdf, or give joint positions: {{ joint1 = 0.0, ... }})"
                        ),
                    ));
                };
                let group = srdf
                    .group_state(name)
                    .map_err(|e| self.err(s.span(), "plant.start", e))?;
                arm.state_at(&group.joints)
                    .map_err(|e| self.err(s.span(), "plant.start", e))?
            }
            Some(s) => {
                let Some(table) = s.get_ref().as_table() else {
                    return Err(self.err(
                        s.span(),
                        "plant.start",
                        "an arm starts at joint positions: { joint1 = 0.0, joint2 = 0.5, ... } \
                         or at an SRDF group state by name",
                    ));
                };
                let mut q = Vec::new();
                for (name, value) in table {
                    let v = value
                        .as_float()
                        .or(value.as_integer().map(|i| i as f64))
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| {
                            self.err(s.span(), &format!("plant.start.{name}"), "must be a number")
                        })?;
                    q.push((name.clone(), v));
                }
                arm.state_at(&q)
                    .map_err(|e| self.err(s.span(), "plant.start", e))?
            }
        };
        let outside = arm.outside_limits(&start);
        if !outside.is_empty() && arm.options().limits == LimitHandling::Kill {
            let s = raw.start.as_ref().map_or(span, |s| s.span());
            return Err(self.err(
                s,
                "plant.start",
                format!(
                    "joints {} start outside their limits, which kill (set plant.joint_limits \
                     to \"ignore\" or a potential to allow it)",
                    outside.join(", ")
                ),
            ));
        }
        Ok((Box::new(arm), start, reach, warnings))
    }

    /// `plant.srdf`: a file relative to the scenario, `false` for none; absent, the robot
    /// package's `srdf/<urdf stem>.srdf` (or one beside the URDF) when there is one.
    fn srdf(
        &self,
        raw: Option<&Spanned<toml::Value>>,
        base: &std::path::Path,
        urdf: &std::path::Path,
    ) -> Result<Option<Srdf>> {
        let path = match raw.map(|r| (r, r.get_ref())) {
            None => Srdf::beside(urdf),
            Some((_, toml::Value::Boolean(false))) => None,
            Some((_, toml::Value::String(f))) => Some(base.join(f)),
            Some((r, _)) => {
                return Err(self.err(
                    r.span(),
                    "plant.srdf",
                    "expected the robot's .srdf file, or false for none",
                ));
            }
        };
        path.map(|p| {
            Srdf::load(&p).map_err(|e| match raw {
                Some(r) => self.err(r.span(), "plant.srdf", e),
                None => e,
            })
        })
        .transpose()
    }

    fn reach(&self, c: &Spanned<RawCost>, model: &RobotModel) -> Result<ReachCost> {
        let key = "task.terminal_cost";
        let raw = c.get_ref();
        if let Some(axes) = &raw.axes {
            return Err(self.err(axes.span(), key, "`axes` belongs to a quadratic cost"));
        }
        self.only(
            c,
            key,
            &[
                "type",
                "link",
                "target",
                "weight",
                "orientation",
                "orientation_weight",
            ],
        )?;
        let Some(link) = &raw.link else {
            return Err(self.err(
                c.span(),
                key,
                "a reach cost needs `link` (e.g. the tool frame)",
            ));
        };
        if model.link_index(link.get_ref()).is_none() {
            return Err(self.err(
                link.span(),
                &format!("{key}.link"),
                format!(
                    "`{}` is not a link of {}; its links are: {}",
                    link.get_ref(),
                    model.name,
                    model.links.join(", ")
                ),
            ));
        }
        let Some(target) = &raw.target else {
            return Err(self.err(c.span(), key, "a reach cost needs `target` [x, y, z]"));
        };
        let target = self.vec3(target, &format!("{key}.target"))?;
        let weight = self.cost_weight(raw, key)?;
        Ok(ReachCost {
            frame: 0,
            link: link.get_ref().clone(),
            target,
            weight,
            orientation: self.orientation_goal(raw, key)?,
        })
    }

    /// `orientation = [x, y, z, w]` and `orientation_weight`, both or neither.
    fn orientation_goal(&self, raw: &RawCost, key: &str) -> Result<Option<OrientationGoal>> {
        let (q, w) = match (&raw.orientation, &raw.orientation_weight) {
            (None, None) => return Ok(None),
            (Some(q), Some(w)) => (q, w),
            (Some(q), None) => {
                return Err(self.err(
                    q.span(),
                    key,
                    "an `orientation` needs its `orientation_weight` (per rad^2)",
                ));
            }
            (None, Some(w)) => {
                return Err(self.err(
                    w.span(),
                    key,
                    "`orientation_weight` needs an `orientation` [x, y, z, w]",
                ));
            }
        };
        let okey = format!("{key}.orientation");
        let xs = self.finite_vec(q, &okey, 4)?;
        let norm = xs.iter().map(|x| x * x).sum::<f64>().sqrt();
        // Rounded quaternions copied from `pathint inspect` (6 decimals) are unit to ~1e-6;
        // anything further off is a typo, not a rotation.
        if (norm - 1.0).abs() > 1e-4 {
            return Err(self.err(
                q.span(),
                &okey,
                format!("must be a unit quaternion [x, y, z, w], got norm {norm}"),
            ));
        }
        Ok(Some(OrientationGoal {
            target: [xs[0] / norm, xs[1] / norm, xs[2] / norm, xs[3] / norm],
            weight: self.non_negative(w, &format!("{key}.orientation_weight"))?,
        }))
    }
}
