//! `sweep` and `figure`: grids of estimates, tables and the paper's figures.

use super::*;
use crate::study::{
    SlitStudy, SweepStudy, SymmetryStudy, finish_slit, finish_sweep, finish_symmetry,
    partial_writer, wrote_shard,
};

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
    if args.shard.is_none() {
        pathint::figure::plot::check_path(&args.out)?;
    } else if args.table.is_some() {
        return Err(Error::Input(
            "--table is for the whole figure: give it to `pathint merge`".into(),
        ));
    }
    let scenario = load_with_seed(&args.scenario, args.seed)?;
    let study = SlitStudy {
        scenario: scenario.name.clone(),
        xs: xs.clone(),
        samples: args.samples,
        seed: scenario.settings.seed,
    };
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let share = shard.share(xs.len());
    let mut writer = args
        .shard
        .map(|s| {
            partial_writer(
                "figure slit",
                &args.scenario,
                &scenario.inputs,
                &study,
                s,
                &args.out,
                xs.len(),
            )
        })
        .transpose()?;
    let line = progress(format!("start position 1/{}", share.len()));
    let rows = pathint::figure::slit::table(
        &scenario,
        args.samples,
        &xs[share.clone()],
        &mut |done, total| line.set(format!("start position {}/{total}", (done + 1).min(total))),
    )?;
    drop(line);
    match writer.as_mut() {
        Some(w) => {
            for (i, row) in share.clone().zip(&rows) {
                w.item(i, row)?;
            }
            writer.expect("sharded").finish()?;
            wrote_shard(shard, &args.out, "start positions", share);
            Ok(())
        }
        None => finish_slit(
            &scenario.name,
            args.samples,
            &rows,
            &args.out,
            args.table.as_deref(),
        ),
    }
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
    let spec = pathint::sweep::SweepSpec {
        source: &source,
        file: &args.scenario,
        param: &args.param,
        states: &args.states,
        time: args.time,
        samples: args.samples,
        seed: args.seed,
    };
    let Some((shard, out)) = args.shard.get() else {
        let line = progress(format!("{} value 1/{}", args.param, args.values.len()));
        let report = pathint::sweep::sweep(&spec, &args.values, &mut |done, total| {
            line.set(format!(
                "{} value {}/{total}",
                args.param,
                (done + 1).min(total)
            ))
        })?;
        drop(line);
        return finish_sweep(&report, args.json, args.table.as_deref());
    };
    if args.table.is_some() || args.json {
        return Err(Error::Input(
            "--table and --json are for the whole sweep: give them to `pathint merge`".into(),
        ));
    }
    let study = SweepStudy {
        param: args.param.clone(),
        values: args.values.clone(),
        states: args.states.clone(),
        time: args.time,
        samples: args.samples,
        seed: args.seed,
    };
    // The sweep rewrites the scenario per value; the files it reads are the scenario's.
    let inputs = Scenario::load(&args.scenario).map_or_else(|_| Vec::new(), |s| s.inputs);
    let mut writer = partial_writer(
        "sweep",
        &args.scenario,
        &inputs,
        &study,
        shard,
        out,
        args.values.len(),
    )?;
    let share = shard.share(args.values.len());
    let line = progress(format!("{} value 1/{}", args.param, share.len()));
    for (done, i) in share.clone().enumerate() {
        writer.item(i, &pathint::sweep::sweep_point(&spec, args.values[i])?)?;
        line.set(format!("{} value {}/{}", args.param, done + 2, share.len()));
    }
    drop(line);
    writer.finish()?;
    wrote_shard(shard, out, "values", share);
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
    if args.shard.is_none() {
        pathint::figure::plot::check_path(&args.out)?;
    }
    let scenario = load_with_seed(&args.scenario, args.seed)?;
    let study = SymmetryStudy {
        scenario: scenario.name.clone(),
        times: args.times.clone(),
        xs: xs.clone(),
        samples: args.samples,
        seed: scenario.settings.seed,
    };
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let share = shard.share(args.times.len());
    let writer = args
        .shard
        .map(|s| {
            partial_writer(
                "figure symmetry",
                &args.scenario,
                &scenario.inputs,
                &study,
                s,
                &args.out,
                args.times.len(),
            )
        })
        .transpose()?;
    let line = progress(format!(
        "{} times x {} states x {} rollouts",
        share.len(),
        xs.len(),
        args.samples
    ));
    let curves = pathint::figure::delayed_choice::symmetry_curves(
        &scenario,
        &args.times[share.clone()],
        &xs,
        args.samples,
    )?;
    drop(line);
    let Some(mut writer) = writer else {
        return finish_symmetry(&study, &curves, &args.out);
    };
    for (i, curve) in share.clone().zip(&curves) {
        writer.item(i, curve)?;
    }
    writer.finish()?;
    wrote_shard(shard, &args.out, "times", share);
    Ok(())
}
