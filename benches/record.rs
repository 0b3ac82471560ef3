//! What a Rerun recording costs: `pathint run` with and without `--record`, the runs
//! alternated so that both see the same machine load. Reported: the median control-step time
//! (what the controller feels: logging runs on a writer thread of its own) and the median
//! wall time of the whole command (what the user waits for: opening the file, the
//! writer's CPU on a shared machine, the final flush), and their ratios.
//!
//! Run with `cargo bench --bench record` (add `-- --quick` for fewer repeats).

use std::process::Command;
use std::time::Instant;

/// Wall seconds and median control-step milliseconds of one `pathint run --json`.
fn run(args: &[&str]) -> (f64, f64) {
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_pathint"))
        .args(args)
        .arg("--json")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("pathint runs");
    let secs = t0.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "pathint {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let step_ms = report["summary"]["median_step_ms"]
        .as_f64()
        .expect("step time");
    (secs, step_ms)
}

fn median(xs: &[f64]) -> f64 {
    pathint::math::median(xs)
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let repeats = if quick { 3 } else { 21 };
    let file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench_record.rrd");
    let file = file.to_str().expect("a UTF-8 path");
    let slit = "scenarios/double_slit.toml";
    let cases: [(&str, Vec<&str>); 3] = [
        ("main job (y = 0)", vec!["run", slit]),
        (
            "100 steps (0,-5,0)",
            vec!["run", slit, "--start", "0,-5,0", "--seed", "2"],
        ),
        (
            "laplace (0,-5,0)",
            vec![
                "run",
                slit,
                "--start",
                "0,-5,0",
                "--seed",
                "2",
                "--sampler",
                "laplace",
            ],
        ),
    ];
    println!(
        "{:<20} {:>9} {:>9} {:>7} {:>9} {:>9} {:>7} {:>8}",
        "case", "step ms", "+record", "ratio", "wall s", "+record", "ratio", "file MB"
    );
    for (name, args) in cases {
        let with: Vec<&str> = args.iter().copied().chain(["--record", file]).collect();
        let reps = if name.starts_with("laplace") {
            repeats.min(3)
        } else {
            repeats
        };
        run(&args);
        run(&with);
        let (mut plain, mut recorded) = (Vec::new(), Vec::new());
        for _ in 0..reps {
            plain.push(run(&args));
            recorded.push(run(&with));
        }
        let wall = |v: &[(f64, f64)]| median(&v.iter().map(|r| r.0).collect::<Vec<_>>());
        let step = |v: &[(f64, f64)]| median(&v.iter().map(|r| r.1).collect::<Vec<_>>());
        let mb = std::fs::metadata(file).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
        let (sp, sr, wp, wr) = (step(&plain), step(&recorded), wall(&plain), wall(&recorded));
        println!(
            "{name:<20} {sp:>9.3} {sr:>9.3} {:>7.3} {wp:>9.3} {wr:>9.3} {:>7.3} {mb:>8.2}",
            sr / sp,
            wr / wp
        );
    }
}
