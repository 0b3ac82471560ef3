//! The numbers of a URDF, checked before anything is built from them: every value finite,
//! shapes of positive size, masses and inertias not negative, damping not negative. Rapier and
//! parry assert on some of these (a negative cylinder radius is a panic there) and silently
//! compute NaN from others.

use rapier3d_urdf::urdf_rs;

/// The magnitude (kg m^2) below which a negative inertia diagonal is the rounding of a zero
/// (exporters write `-5.42101e-20`): far below any body's, a micro-gram at a micrometre.
pub const ROUNDING: f64 = 1e-12;

/// Sets to zero the inertia diagonals that are negative by rounding only (above
/// `-ROUNDING`), and names the links changed. urdfdom takes such a file as it is.
pub fn zero_rounded_inertias(robot: &mut urdf_rs::Robot) -> Vec<String> {
    let mut changed = Vec::new();
    for link in &mut robot.links {
        let i = &mut link.inertial.inertia;
        let mut touched = false;
        for d in [&mut i.ixx, &mut i.iyy, &mut i.izz] {
            if *d < 0.0 && *d > -ROUNDING {
                *d = 0.0;
                touched = true;
            }
        }
        if touched {
            changed.push(link.name.clone());
        }
    }
    changed
}

/// The first value that cannot be simulated, as `where: what`.
pub fn first_problem(robot: &urdf_rs::Robot) -> Option<String> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let pose = |p: &urdf_rs::Pose| finite(&p.xyz.0) && finite(&p.rpy.0);
    for link in &robot.links {
        let at = |what: &str| Some(format!("link `{}`: {what}", link.name));
        let inertial = &link.inertial;
        let i = &inertial.inertia;
        if !pose(&inertial.origin) {
            return at("the inertial <origin> is not finite");
        }
        let m = inertial.mass.value;
        if !(m.is_finite() && m >= 0.0) {
            return at(&format!("mass {m} (must be finite and not negative)"));
        }
        let tensor = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
        if !finite(&tensor) || i.ixx < 0.0 || i.iyy < 0.0 || i.izz < 0.0 {
            return at(&format!(
                "inertia {tensor:?} (must be finite, its diagonal not negative)"
            ));
        }
        let geometries = link
            .visual
            .iter()
            .map(|v| ("visual", &v.origin, &v.geometry))
            .chain(
                link.collision
                    .iter()
                    .map(|c| ("collision", &c.origin, &c.geometry)),
            );
        for (kind, origin, geometry) in geometries {
            if !pose(origin) {
                return at(&format!("a <{kind}> <origin> is not finite"));
            }
            let positive = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x > 0.0);
            let (ok, what) = match geometry {
                urdf_rs::Geometry::Box { size } => {
                    (positive(&size.0), format!("box size {:?}", size.0))
                }
                urdf_rs::Geometry::Cylinder { radius, length } => (
                    positive(&[*radius, *length]),
                    format!("cylinder radius {radius} length {length}"),
                ),
                urdf_rs::Geometry::Capsule { radius, length } => (
                    positive(&[*radius]) && length.is_finite() && *length >= 0.0,
                    format!("capsule radius {radius} length {length}"),
                ),
                urdf_rs::Geometry::Sphere { radius } => {
                    (positive(&[*radius]), format!("sphere radius {radius}"))
                }
                urdf_rs::Geometry::Mesh { scale, .. } => {
                    let s = scale.map_or([1.0; 3], |s| s.0);
                    (
                        finite(&s) && s.iter().all(|v| *v != 0.0),
                        format!("mesh scale {s:?}"),
                    )
                }
            };
            if !ok {
                return at(&format!(
                    "<{kind}> {what}: sizes must be finite and positive"
                ));
            }
        }
    }
    for j in &robot.joints {
        let at = |what: String| Some(format!("joint `{}`: {what}", j.name));
        if !pose(&j.origin) {
            return at("its <origin> is not finite".into());
        }
        if !finite(&j.axis.xyz.0) {
            return at(format!("axis {:?} is not finite", j.axis.xyz.0));
        }
        if let Some(d) = &j.dynamics
            && !(d.damping.is_finite() && d.damping >= 0.0)
        {
            return at(format!(
                "damping {} (must be finite and not negative)",
                d.damping
            ));
        }
        if let Some(m) = &j.mimic {
            let (k, o) = (m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0));
            if !finite(&[k, o]) {
                return at(format!("mimic multiplier {k} offset {o} are not finite"));
            }
        }
        let (lo, hi) = (j.limit.lower, j.limit.upper);
        if lo.is_nan() || hi.is_nan() {
            return at(format!("limits [{lo}, {hi}] are not numbers"));
        }
        let (speed, effort) = (j.limit.velocity, j.limit.effort);
        if !(speed.is_finite() && speed >= 0.0 && effort.is_finite() && effort >= 0.0) {
            return at(format!(
                "limit velocity {speed} effort {effort} (must be finite and not negative)"
            ));
        }
    }
    None
}
