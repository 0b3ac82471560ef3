//! `sweep` and `figure`: grids of estimates, tables and the paper's figures.

use super::*;

/// One line `NAME (UNIT, end of each episode): v0 v1 ..` when some episode has the value
/// (`-` where one has not).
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

pub(crate) fn figure_slit(args: &SlitArgs) -> Result<()> {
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

pub(crate) fn sweep(args: &SweepArgs) -> Result<()> {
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
        print_json(&report);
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

pub(crate) fn figure_delayed_choice(args: &DelayedChoiceArgs) -> Result<()> {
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

pub(crate) fn figure_symmetry(args: &SymmetryArgs) -> Result<()> {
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
