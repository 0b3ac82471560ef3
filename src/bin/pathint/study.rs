//! Sharded studies: what each command's partial result holds, and `merge`, which makes the
//! command's own output of them with the same code as the unsharded command.

use super::*;
use pathint::episode::EpisodeRecord;
use pathint::figure::delayed_choice::SymmetryCurve;
use pathint::figure::slit::SlitRow;
use pathint::shard::{Header, PartialWriter};
use pathint::sweep::{Sweep, SweepPoint};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Opens a shard's partial result, the header written at once (`merge --status` then sees the
/// shard started).
pub(crate) fn partial_writer(
    command: &str,
    scenario: &Path,
    inputs: &[std::path::PathBuf],
    settings: &impl Serialize,
    shard: Shard,
    out: &Path,
    items: usize,
) -> Result<PartialWriter> {
    let text = std::fs::read_to_string(scenario).map_err(|source| Error::Io {
        path: scenario.to_path_buf(),
        source,
    })?;
    let settings = serde_json::to_value(settings).expect("settings serialise");
    let header = Header::new(command, scenario, &text, inputs, settings, shard, items);
    PartialWriter::create(out, &header)
}

/// Says what a shard wrote.
pub(crate) fn wrote_shard(shard: Shard, out: &Path, what: &str, share: std::ops::Range<usize>) {
    if share.is_empty() {
        println!(
            "shard {shard}: no {what} (the study has fewer than shards); wrote {}",
            out.display()
        );
    } else {
        println!(
            "shard {shard}: {what} {} to {} of the study; wrote {}",
            share.start,
            share.end - 1,
            out.display()
        );
    }
}

/// A `run` study: every setting its episodes depend on beyond the scenario file, and what its
/// report prints.
#[derive(Serialize, Deserialize)]
pub(crate) struct RunStudy {
    pub(crate) scenario: String,
    pub(crate) sampler: String,
    pub(crate) samples: usize,
    pub(crate) seed: u64,
    pub(crate) start: Vec<f64>,
    pub(crate) episodes: usize,
    pub(crate) compare: Option<String>,
    pub(crate) package_paths: Vec<PathBuf>,
    pub(crate) total_steps: usize,
    pub(crate) dt: f64,
    #[serde(
        serialize_with = "pathint::report::finite_or_string",
        deserialize_with = "pathint::report::number_or_name"
    )]
    pub(crate) deadline_ms: f64,
    /// The true plant's noise as a share of `nu` (`noise.plant`).
    #[serde(default = "one")]
    pub(crate) plant_noise: f64,
    /// The scenario keys set on the command line (`--set`), in order.
    #[serde(default)]
    pub(crate) set: Vec<(String, String)>,
}

fn one() -> f64 {
    1.0
}

/// One episode of a `run` study: the controller's, and the baseline's on the same noise.
#[derive(Serialize, Deserialize)]
pub(crate) struct RunItem {
    pub(crate) episode: EpisodeRecord,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) baseline: Option<EpisodeRecord>,
}

/// Prints a run's report (readable, or JSON).
pub(crate) fn print_run(
    study: &RunStudy,
    episodes: &[EpisodeReport],
    baseline: Option<&[EpisodeReport]>,
    json: bool,
) {
    let deterministic = baseline.filter(|_| study.compare.as_deref() == Some("deterministic"));
    let exact = baseline.filter(|_| study.compare.as_deref() == Some("exact"));
    let comparison = deterministic.map(|d| compare(episodes, d, study.total_steps, study.dt));
    let out = RunReport {
        scenario: &study.scenario,
        sampler: &study.sampler,
        samples: study.samples,
        seed: study.seed,
        plant_noise: study.plant_noise,
        start: &study.start,
        episodes,
        summary: summarize(episodes, study.deadline_ms),
        deterministic: deterministic.map(|d| BaselineReport::new(d, study.deadline_ms)),
        exact: exact.map(|d| BaselineReport::new(d, study.deadline_ms)),
        comparison,
    };
    if json {
        print_json(&out);
    } else {
        print!("{out}");
    }
}

/// A `sweep` study.
#[derive(Serialize, Deserialize)]
pub(crate) struct SweepStudy {
    pub(crate) param: String,
    pub(crate) values: Vec<f64>,
    pub(crate) states: Vec<f64>,
    pub(crate) time: f64,
    pub(crate) samples: Option<usize>,
    pub(crate) seed: Option<u64>,
}

/// A `figure slit` study.
#[derive(Serialize, Deserialize)]
pub(crate) struct SlitStudy {
    pub(crate) scenario: String,
    pub(crate) xs: Vec<f64>,
    pub(crate) samples: usize,
    pub(crate) seed: u64,
}

/// A `figure symmetry` study.
#[derive(Serialize, Deserialize)]
pub(crate) struct SymmetryStudy {
    pub(crate) scenario: String,
    pub(crate) times: Vec<f64>,
    pub(crate) xs: Vec<f64>,
    pub(crate) samples: usize,
    pub(crate) seed: u64,
}

/// Draws the symmetry figure of its curves.
pub(crate) fn finish_symmetry(
    study: &SymmetryStudy,
    curves: &[SymmetryCurve],
    out: &Path,
) -> Result<()> {
    let panel = pathint::figure::delayed_choice::symmetry_panel(
        &study.scenario,
        &study.xs,
        study.samples,
        curves,
    );
    pathint::figure::plot::draw(out, &[panel], 1)?;
    println!("wrote {}", out.display());
    Ok(())
}

pub(crate) fn merge(args: &MergeArgs) -> Result<()> {
    if args.status {
        return status(&args.files);
    }
    let study = pathint::shard::gather(&args.files)?;
    let command = study.header.command.clone();
    let refuse = |option: &str, given: bool| -> Result<()> {
        if given {
            return Err(Error::Input(format!(
                "{option} is not for a `{command}` study"
            )));
        }
        Ok(())
    };
    match command.as_str() {
        "run" => {
            refuse("--out", args.out.is_some())?;
            refuse("--table", args.table.is_some())?;
            let settings: RunStudy = study.settings()?;
            let items: Vec<RunItem> = study.items()?;
            let mut episodes = Vec::with_capacity(items.len());
            let mut baseline = Vec::new();
            for item in items {
                episodes.push(EpisodeReport::from(item.episode));
                baseline.extend(item.baseline.map(EpisodeReport::from));
            }
            if settings.compare.is_some() && baseline.len() != episodes.len() {
                return Err(Error::Input(format!(
                    "the study compares with `{}`, but {} of its {} episodes have no baseline \
                     episode",
                    settings.compare.as_deref().unwrap_or_default(),
                    episodes.len() - baseline.len(),
                    episodes.len()
                )));
            }
            let baseline = settings.compare.is_some().then_some(baseline.as_slice());
            print_run(&settings, &episodes, baseline, args.json);
            Ok(())
        }
        "sweep" => {
            refuse("--out", args.out.is_some())?;
            let settings: SweepStudy = study.settings()?;
            let points: Vec<SweepPoint> = study.items()?;
            let report = pathint::sweep::assemble(&settings.param, settings.time, points);
            finish_sweep(&report, args.json, args.table.as_deref())
        }
        "figure slit" => {
            refuse("--json", args.json)?;
            let out = args.out.as_ref().ok_or_else(|| {
                Error::Input("a `figure slit` study needs --out PICTURE (.svg or .png)".into())
            })?;
            pathint::figure::plot::check_path(out)?;
            let settings: SlitStudy = study.settings()?;
            let rows: Vec<SlitRow> = study.items()?;
            finish_slit(
                &settings.scenario,
                settings.samples,
                &rows,
                out,
                args.table.as_deref(),
            )
        }
        "figure symmetry" => {
            refuse("--json", args.json)?;
            refuse("--table", args.table.is_some())?;
            let out = args.out.as_ref().ok_or_else(|| {
                Error::Input("a `figure symmetry` study needs --out PICTURE (.svg or .png)".into())
            })?;
            pathint::figure::plot::check_path(out)?;
            let settings: SymmetryStudy = study.settings()?;
            let curves: Vec<SymmetryCurve> = study.items()?;
            finish_symmetry(&settings, &curves, out)
        }
        other => Err(Error::Input(format!(
            "partial results of `{other}`: this pathint merges `run`, `sweep`, `figure slit` \
             and `figure symmetry`"
        ))),
    }
}

/// `merge --status`: one line per shard; an error (exit 2) unless every one is complete.
fn status(files: &[PathBuf]) -> Result<()> {
    let shards = pathint::shard::status(files)?;
    for s in &shards {
        let files: Vec<String> = s.files.iter().map(|f| f.display().to_string()).collect();
        println!(
            "shard {:>7}  {:<10}  {:>5} of {:<5} items  {}",
            s.shard,
            s.state,
            s.items,
            s.share,
            files.join(", ")
        );
    }
    let unfinished: Vec<&str> = shards
        .iter()
        .filter(|s| s.state != "complete")
        .map(|s| s.shard.as_str())
        .collect();
    if unfinished.is_empty() {
        println!("all {} shards complete", shards.len());
        return Ok(());
    }
    Err(Error::Input(format!(
        "{} of {} shards not complete: {}",
        unfinished.len(),
        shards.len(),
        unfinished.join(", ")
    )))
}

/// Prints a sweep's report (readable, or JSON) and writes its table.
pub(crate) fn finish_sweep(report: &Sweep, json: bool, table: Option<&Path>) -> Result<()> {
    if let Some(table) = table {
        pathint::figure::write_table(table, &report.rows)?;
    }
    if json {
        print_json(report);
        return Ok(());
    }
    let param = &report.param;
    println!(
        "{:>10} {:>8} {:>10} {:>10} {:>10} {:>9} {:>7}",
        param, "x", "J", "u", "u se", "ess", "alive"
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
            "  {param} = {}: {:.4} +- {:.4}{nu_t}{theory}",
            s.value, s.slope, s.std_error
        );
    }
    match (report.sign_change, report.sign_change_nu_t) {
        (Some(v), Some(nt)) => println!(
            "the slope changes sign at {param} = {v:.4} (nu T = {nt:.4}; theory: nu T = 1)"
        ),
        (Some(v), None) => println!("the slope changes sign at {param} = {v:.4}"),
        _ => println!("the slope does not change sign over these values"),
    }
    Ok(())
}

/// Draws Fig. 2 of a table, writes the table, and prints how far the estimates are from the
/// closed form.
pub(crate) fn finish_slit(
    scenario: &str,
    samples: usize,
    rows: &[SlitRow],
    out: &Path,
    table: Option<&Path>,
) -> Result<()> {
    let panel = pathint::figure::slit::panel(scenario, samples, rows);
    pathint::figure::plot::draw(out, &[panel], 1)?;
    if let Some(table) = table {
        pathint::figure::write_table(table, rows)?;
    }
    let errors: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.exact.map(|e| (r.laplace_mc - e).abs()))
        .collect();
    println!("wrote {}", out.display());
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
            "max |J_laplace_mc - J_exact| = {max:.4} over {} points (N = {samples})",
            errors.len(),
        );
        println!("J_laplace - J_exact from {lo:.4} to {hi:.4}");
        println!(
            "naive MC: every rollout died at {dead} of {} points",
            rows.len()
        );
    }
    Ok(())
}
