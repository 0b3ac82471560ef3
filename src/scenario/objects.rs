//! `[[object]]` tables, the places things start at, and the costs that name an object.

use super::schema::{RawCost, RawObject, RawPlant};
use super::start::{Place, Ring};
use super::validate::{Context, toml_number};
use crate::cost::{BehindCost, ObjectGoal, Pusher, QuadraticCost, RunningCost};
use crate::error::Result;
use crate::plant::{Material, Motion, Object, Plant, PointMass, Solid};
use toml::Spanned;

impl Context<'_> {
    /// A place: `len` numbers (an object's `[x, y]` gets yaw 0), or
    /// `{ ring = R, center = [...] }` with a centre of `len` numbers (default the origin).
    pub(super) fn place(&self, v: &Spanned<toml::Value>, key: &str, what: &str) -> Result<Place> {
        let lens: &[usize] = if what == "object" { &[2, 3] } else { &[3] };
        let numbers = |value: &toml::Value| -> Option<Vec<f64>> {
            let a = value.as_array()?;
            let xs: Option<Vec<f64>> = a.iter().map(toml_number).collect();
            xs.filter(|xs| lens.contains(&xs.len()) && xs.iter().all(|x| x.is_finite()))
        };
        let padded = |mut xs: Vec<f64>| {
            xs.resize(3, 0.0);
            [xs[0], xs[1], xs[2]]
        };
        let form = if what == "object" {
            "[x, y] or [x, y, yaw]"
        } else {
            "[x, y, z]"
        };
        let bad = |msg: String| self.err(v.span(), key, msg);
        if let Some(table) = v.get_ref().as_table() {
            if let Some(k) = table.keys().find(|k| *k != "ring" && *k != "center") {
                return Err(bad(format!(
                    "unknown key `{k}`: a random start is {{ ring = R, center = {form} }}"
                )));
            }
            let radius = table.get("ring").and_then(toml_number);
            let Some(radius) = radius.filter(|r| r.is_finite() && *r >= 0.0) else {
                return Err(bad(
                    "a random start needs `ring`, the radius (m, >= 0) of the circle in the \
                     horizontal plane its place is drawn on"
                        .into(),
                ));
            };
            let center = match table.get("center") {
                None => [0.0; 3],
                Some(c) => {
                    padded(numbers(c).ok_or_else(|| bad(format!("`center` must be {form}")))?)
                }
            };
            return Ok(Place::Ring(Ring { center, radius }));
        }
        match numbers(v.get_ref()) {
            Some(xs) => Ok(Place::At(padded(xs))),
            None => Err(bad(format!(
                "a {what} starts at {form}, or on a ring: {{ ring = R, center = {form} }}"
            ))),
        }
    }

    /// An `[[object]]` table and its start.
    pub(super) fn object(&self, raw: &Spanned<RawObject>) -> Result<(Object, Place)> {
        let o = raw.get_ref();
        let key = |k: &str| format!("object.{k}");
        let positive = |v: &Option<Spanned<f64>>, k: &str| -> Result<f64> {
            match v {
                Some(v) => self.positive(v, &key(k)),
                None => Err(self.err(
                    raw.span(),
                    &key(k),
                    format!("is required for a {}", o.shape.get_ref()),
                )),
            }
        };
        let solid = match o.shape.get_ref().as_str() {
            "cylinder" => Solid::Cylinder {
                radius: positive(&o.radius, "radius")?,
                half_height: positive(&o.half_height, "half_height")?,
            },
            "ball" => Solid::Ball {
                radius: positive(&o.radius, "radius")?,
            },
            "box" => {
                let Some(h) = &o.half_extents else {
                    return Err(self.err(
                        raw.span(),
                        &key("half_extents"),
                        "is required for a box",
                    ));
                };
                let h = self.vec3(h, &key("half_extents"))?;
                Solid::Cuboid { half: h }
            }
            "mesh" => self.mesh_solid(raw)?,
            other => {
                return Err(self.err(
                    o.shape.span(),
                    &key("shape"),
                    format!(
                        "unknown shape \"{other}\": expected \"cylinder\", \"box\", \"ball\" \
                         or \"mesh\""
                    ),
                ));
            }
        };
        let mesh_key = [("mesh", o.mesh.is_some()), ("scale", o.scale.is_some())];
        if let Some((k, _)) = mesh_key.iter().find(|(_, present)| *present)
            && o.shape.get_ref() != "mesh"
        {
            return Err(self.err(raw.span(), &key(k), "belongs to a shape = \"mesh\" object"));
        }
        let or = |v: &Option<Spanned<f64>>, k: &str, default: f64| -> Result<f64> {
            v.as_ref()
                .map_or(Ok(default), |v| self.non_negative(v, &key(k)))
        };
        let object = Object {
            name: o.name.get_ref().clone(),
            solid,
            mass: match &o.mass {
                Some(m) => self.positive(m, &key("mass"))?,
                None => 1.0,
            },
            material: Material {
                friction: or(&o.friction, "friction", 0.5)?,
                restitution: or(&o.restitution, "restitution", 0.0)?,
            },
            damping: or(&o.damping, "damping", 0.0)?,
            angular_damping: or(&o.angular_damping, "angular_damping", 0.0)?,
            height: match &o.height {
                Some(h) if h.get_ref().is_finite() => *h.get_ref(),
                Some(h) => return Err(self.err(h.span(), &key("height"), "must be finite")),
                None => 0.0,
            },
            motion: match o.motion.as_ref().map(|m| (m.get_ref().as_str(), m.span())) {
                None | Some(("planar", _)) => Motion::Planar,
                Some(("free", _)) => Motion::Free,
                Some((other, span)) => {
                    return Err(self.err(
                        span,
                        &key("motion"),
                        format!("unknown motion \"{other}\": expected \"planar\" or \"free\""),
                    ));
                }
            },
        };
        object
            .check()
            .map_err(|e| self.err(raw.span(), "object", e))?;
        let place = match &o.start {
            Some(s) => self.place(s, &key("start"), "object")?,
            None => Place::At([0.0; 3]),
        };
        Ok((object, place))
    }

    /// A `shape = "mesh"` object's solid: the convex hull of the vertices of `mesh` (an STL,
    /// OBJ or DAE file, relative to the scenario), scaled by `scale` (default 1 on each axis).
    fn mesh_solid(&self, raw: &Spanned<RawObject>) -> Result<Solid> {
        let o = raw.get_ref();
        let Some(file) = &o.mesh else {
            return Err(self.err(
                raw.span(),
                "object.mesh",
                "is required for a mesh: the file (STL, OBJ or DAE) whose convex hull the \
                 object is",
            ));
        };
        let scale = match &o.scale {
            Some(v) => {
                let s = self.vec3(v, "object.scale")?;
                if s.iter().any(|x| *x <= 0.0) {
                    return Err(self.err(v.span(), "object.scale", "must be > 0 on each axis"));
                }
                s
            }
            None => [1.0; 3],
        };
        let base = self.path.parent().unwrap_or(std::path::Path::new("."));
        let path = base.join(file.get_ref());
        let bad = |why: String| {
            self.err(
                file.span(),
                "object.mesh",
                format!("{} is not a readable mesh: {why}", path.display()),
            )
        };
        if !path.is_file() {
            return Err(bad("no such file".into()));
        }
        self.read_input(&path);
        let triangles = crate::urdf::mesh::read(&path, scale).map_err(bad)?;
        let vertices: Vec<[f32; 3]> = triangles
            .iter()
            .flat_map(|t| t.vertices.iter().copied())
            .collect();
        Solid::hull(&vertices).map_err(bad)
    }

    /// The keys of a point mass that pushes objects: its solid, surface and damping.
    pub(super) fn pusher(&self, raw: &RawPlant, plant: PointMass) -> Result<PointMass> {
        let span = |v: &Option<Spanned<f64>>| v.as_ref().map_or(0..0, |v| v.span());
        let mut plant = plant;
        if let Some(h) = &raw.half_height {
            let half_height = self.positive(h, "plant.half_height")?;
            let radius = plant.solid().plan_radius();
            plant = plant
                .with_solid(Solid::Cylinder {
                    radius,
                    half_height,
                })
                .map_err(|e| self.err(h.span(), "plant.half_height", e))?;
        }
        let or = |v: &Option<Spanned<f64>>, k: &str, default: f64| -> Result<f64> {
            v.as_ref().map_or(Ok(default), |v| self.non_negative(v, k))
        };
        let material = Material {
            friction: or(&raw.friction, "plant.friction", 0.5)?,
            restitution: or(&raw.restitution, "plant.restitution", 0.0)?,
        };
        let damping = or(&raw.damping, "plant.damping", 0.0)?;
        plant
            .with_material(material)
            .and_then(|p| p.with_damping(damping))
            .map_err(|e| self.err(span(&raw.damping), "plant", e))
    }

    /// The x and y coordinates of the object a cost names, with the name.
    fn named_object<P: Plant>(
        &self,
        raw: &Spanned<RawCost>,
        plant: &P,
        key: &str,
    ) -> Result<(String, [usize; 2])> {
        let c = raw.get_ref();
        let Some(name) = &c.object else {
            return Err(self.err(
                raw.span(),
                key,
                format!("a `{}` cost needs `object`", c.kind.get_ref()),
            ));
        };
        let index = |axis: &str| plant.coordinate_index(&format!("{}.{axis}", name.get_ref()));
        match (index("x"), index("y")) {
            (Some(x), Some(y)) => Ok((name.get_ref().clone(), [x, y])),
            _ => Err(self.err(
                name.span(),
                key,
                format!("no [[object]] is named \"{}\"", name.get_ref()),
            )),
        }
    }

    /// `{ type = "object", object = NAME, target = [x, y], weight = w }`: quadratic in the
    /// object's planar position, with the goal it sets.
    pub(super) fn object_cost<P: Plant>(
        &self,
        raw: &Spanned<RawCost>,
        plant: &P,
        key: &str,
    ) -> Result<(QuadraticCost, ObjectGoal)> {
        let c = raw.get_ref();
        self.only(raw, key, &["type", "object", "target", "weight"])?;
        let (object, indices) = self.named_object(raw, plant, key)?;
        let target = match &c.target {
            Some(t) => self.finite_vec(t, &format!("{key}.target"), 2)?,
            None => vec![0.0; 2],
        };
        let cost = QuadraticCost {
            indices: indices.to_vec(),
            target: target.clone(),
            weight: self.cost_weight(c, key)?,
        };
        let goal = ObjectGoal {
            object,
            indices,
            target: [target[0], target[1]],
        };
        Ok((cost, goal))
    }

    /// The `[[object]]` tables, each with its start.
    pub(super) fn objects(&self, raw: &[Spanned<RawObject>]) -> Result<(Vec<Object>, Vec<Place>)> {
        Ok(raw
            .iter()
            .map(|o| self.object(o))
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .unzip())
    }

    /// The end cost: an `object` cost (which sets the reported object goal, `goal`) or a
    /// quadratic one.
    pub(super) fn end_cost<P: Plant>(
        &self,
        c: &Spanned<RawCost>,
        plant: &P,
        goal: &mut Option<ObjectGoal>,
    ) -> Result<QuadraticCost> {
        let key = "task.terminal_cost";
        if c.get_ref().kind.get_ref() == "object" {
            let (cost, g) = self.object_cost(c, plant, key)?;
            *goal = Some(g);
            return Ok(cost);
        }
        self.cost(c, plant, key)
    }

    /// The running costs: `object` (the first sets the reported object goal, unless the end
    /// cost did), `behind` and quadratic ones.
    pub(super) fn running_costs<P: Plant>(
        &self,
        raw: &[Spanned<RawCost>],
        plant: &P,
        goal: &mut Option<ObjectGoal>,
    ) -> Result<Vec<RunningCost>> {
        let key = "task.running_cost";
        raw.iter()
            .map(|c| {
                Ok(match c.get_ref().kind.get_ref().as_str() {
                    "object" => {
                        let (cost, g) = self.object_cost(c, plant, key)?;
                        goal.get_or_insert(g);
                        RunningCost::Quadratic(cost)
                    }
                    "behind" => RunningCost::Behind(self.behind_cost(c, plant, key)?),
                    _ => RunningCost::Quadratic(self.cost(c, plant, key)?),
                })
            })
            .collect()
    }

    /// `{ type = "behind", object = NAME, target = [x, y], offset = d, weight = w }`, and
    /// `link = NAME` for an arm (the link that pushes, drawn to the spot at the object's
    /// height).
    pub(super) fn behind_cost<P: Plant>(
        &self,
        raw: &Spanned<RawCost>,
        plant: &P,
        key: &str,
    ) -> Result<BehindCost> {
        let c = raw.get_ref();
        let (name, object) = self.named_object(raw, plant, key)?;
        let height = plant
            .objects()
            .iter()
            .find(|o| o.name == name)
            .map_or(0.0, |o| o.height);
        let pusher = match &c.link {
            Some(link) => match plant.frame_index(link.get_ref()) {
                Some(frame) => Pusher::Frame { frame, height },
                None if plant.world_axis(0).is_some() => {
                    return Err(self.err(
                        link.span(),
                        key,
                        "`link` names an arm's pushing link; a point mass pushes with itself",
                    ));
                }
                None => {
                    return Err(self.err(
                        link.span(),
                        key,
                        format!("`{}` is not a link of the robot", link.get_ref()),
                    ));
                }
            },
            None if plant.world_axis(0).is_some() && plant.world_axis(1).is_some() => {
                Pusher::Coordinates([0, 1])
            }
            None => {
                return Err(self.err(
                    raw.span(),
                    key,
                    "an arm's `behind` cost needs `link`, the link that pushes (its tool)",
                ));
            }
        };
        let allowed: &[&str] = match pusher {
            Pusher::Coordinates(_) => &["type", "object", "target", "offset", "weight"],
            Pusher::Frame { .. } => &["type", "object", "link", "target", "offset", "weight"],
        };
        self.only(raw, key, allowed)?;
        let target = match &c.target {
            Some(t) => self.finite_vec(t, &format!("{key}.target"), 2)?,
            None => vec![0.0; 2],
        };
        let offset = match &c.offset {
            Some(o) => self.non_negative(o, &format!("{key}.offset"))?,
            None => 0.0,
        };
        Ok(BehindCost {
            pusher,
            object,
            goal: [target[0], target[1]],
            offset,
            weight: self.cost_weight(c, key)?,
        })
    }

    /// Refuses the keys of a cost that its type does not take.
    pub(super) fn only(&self, raw: &Spanned<RawCost>, key: &str, allowed: &[&str]) -> Result<()> {
        let c = raw.get_ref();
        let present = [
            ("axes", c.axes.is_some()),
            ("target", c.target.is_some()),
            ("weight", c.weight.is_some()),
            ("link", c.link.is_some()),
            ("orientation", c.orientation.is_some()),
            ("orientation_weight", c.orientation_weight.is_some()),
            ("object", c.object.is_some()),
            ("offset", c.offset.is_some()),
        ];
        match present.iter().find(|(k, p)| *p && !allowed.contains(k)) {
            Some((k, _)) => Err(self.err(
                raw.span(),
                key,
                format!("`{k}` does not belong to a `{}` cost", c.kind.get_ref()),
            )),
            None => Ok(()),
        }
    }
}
