//! `inspect`: a URDF's links, joints, mass and one link's pose.

use super::*;

pub(crate) fn inspect(args: &InspectArgs) -> Result<()> {
    let packages = pathint::urdf::PackagePaths::with_environment(args.package_paths.clone());
    let q = joint_values(args)?;
    let report = pathint::urdf::inspect::inspect(
        &args.urdf,
        &packages,
        &q,
        args.link.as_deref(),
        args.hull_vertices.0,
    )?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if args.json {
        print_json(&report);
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

/// `--q` as joint values: the assignments given, or the SRDF group state named.
fn joint_values(args: &InspectArgs) -> Result<Vec<(String, f64)>> {
    let states: Vec<&str> = args
        .q
        .iter()
        .filter_map(|v| match v {
            JointValue::State(name) => Some(name.as_str()),
            JointValue::Set(..) => None,
        })
        .collect();
    let [state] = states[..] else {
        if !states.is_empty() {
            return Err(Error::Input(format!(
                "--q names {} group states ({}); give one, or joint values NAME=VALUE,...",
                states.len(),
                states.join(", ")
            )));
        }
        return Ok(args
            .q
            .iter()
            .filter_map(|v| match v {
                JointValue::Set(name, value) => Some((name.clone(), *value)),
                JointValue::State(_) => None,
            })
            .collect());
    };
    if args.q.len() > 1 {
        return Err(Error::Input(format!(
            "--q {state}: a group state stands alone; give it, or joint values NAME=VALUE,..."
        )));
    }
    let path = match &args.srdf {
        Some(p) => p.clone(),
        None => pathint::urdf::srdf::Srdf::beside(&args.urdf).ok_or_else(|| {
            Error::Input(format!(
                "--q {state} names an SRDF group state, and {} has no SRDF in its package \
                 (srdf/<urdf stem>.srdf) or beside it: give --srdf FILE, or joint values \
                 NAME=VALUE,...",
                args.urdf.display()
            ))
        })?,
    };
    let srdf = pathint::urdf::srdf::Srdf::load(&path)?;
    for w in &srdf.warnings {
        eprintln!("warning: {w}");
    }
    Ok(srdf.group_state(state)?.joints.clone())
}
