//! The Slurm recipe of examples/slurm on a real Slurm: a single-node cluster (Debian's
//! slurm-wlm and munge) started here by examples/slurm/local_cluster.sh, job arrays of a
//! 40-episode run and a sweep in 4 shards each, merge jobs that depend on them
//! (`--dependency=afterok`), the merged outputs against the unsharded commands', and one
//! failed shard run again alone.
//!
//! Where Slurm is not installed, or the test is not root, the test says why and passes; with
//! `PATHINT_REQUIRE_SLURM` set (as .ci/run sets it, having installed Slurm) it fails instead.

mod common;

use common::{assert_same_but_timings, json, pathint};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Why the test cannot run here, if it cannot.
fn why_not() -> Option<String> {
    for tool in ["munged", "slurmctld", "slurmd", "sbatch", "squeue"] {
        let found = Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .is_ok_and(|o| o.status.success());
        if !found {
            return Some(format!(
                "{tool} is not installed (apt-get install slurm-wlm munge, as .ci/run does)"
            ));
        }
    }
    let uid = Command::new("id").arg("-u").output().ok()?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Some("the test's Slurm daemons run as root, and this is not root".into());
    }
    None
}

/// The cluster, stopped when the test ends (passed or failed).
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Self {
        let out = Command::new(root().join("examples/slurm/local_cluster.sh"))
            .arg("start")
            .arg(dir)
            .output()
            .expect("the cluster script runs");
        let cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
        };
        assert!(
            out.status.success(),
            "the single-node Slurm did not start: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        cluster
    }

    /// A Slurm command against this cluster, in the repository (where the jobs start).
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf)
            .env("PATHINT", env!("CARGO_BIN_EXE_pathint"))
            .current_dir(root());
        c
    }

    /// `sbatch --parsable ARGS`: the job's id.
    fn submit(&self, args: &[&str]) -> String {
        let out = self
            .command("sbatch")
            .arg("--parsable")
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "sbatch {args:?}: {}",
            text(&out.stderr)
        );
        text(&out.stdout).trim().to_string()
    }

    /// Waits until `jobs` have left the queue; fails if one waits on a dependency that
    /// cannot be met (a shard failed), showing the logs.
    fn wait(&self, jobs: &[&str]) {
        let started = Instant::now();
        loop {
            let out = self
                .command("squeue")
                .args(["-h", "-o", "%i %T %r", "-j", &jobs.join(",")])
                .output()
                .unwrap();
            let queue = text(&out.stdout);
            if queue.trim().is_empty() {
                return;
            }
            if queue.contains("DependencyNeverSatisfied") || started.elapsed() > TIMEOUT {
                panic!("jobs did not finish:\n{queue}\nlogs:\n{}", self.logs());
            }
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    fn logs(&self) -> String {
        let mut all = String::new();
        for entry in std::fs::read_dir(&self.dir).unwrap().flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "log") {
                all += &format!("== {}\n", path.display());
                all += &std::fs::read_to_string(&path).unwrap_or_default();
            }
        }
        all
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(root().join("examples/slurm/local_cluster.sh"))
            .arg("stop")
            .arg(&self.dir)
            .output();
    }
}

/// Longest wait for a study's jobs.
const TIMEOUT: Duration = Duration::from_secs(600);

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The README's recipe for `args` in `shards` shards: the array, then the merge job after
/// it; returns the two job ids.
fn submit_study(cluster: &Cluster, out: &Path, shards: usize, args: &[&str]) -> [String; 2] {
    let out_s = out.to_str().unwrap();
    let logs = cluster.dir.join("shard-%A_%a.log");
    let n = shards.to_string();
    let mut array = vec![
        format!("--array=0-{}", shards - 1),
        format!("--output={}", logs.display()),
        "examples/slurm/study.sbatch".into(),
        n.clone(),
        out_s.into(),
    ];
    array.extend(args.iter().map(|s| s.to_string()));
    let array: Vec<&str> = array.iter().map(|s| s.as_str()).collect();
    let array_job = cluster.submit(&array);
    let merged = format!("--output={out_s}/merged.json");
    let merge_log = format!("--error={}/merge-%j.log", cluster.dir.display());
    let merge_job = cluster.submit(&[
        &format!("--dependency=afterok:{array_job}"),
        &merged,
        &merge_log,
        "examples/slurm/merge.sbatch",
        &n,
        out_s,
        "--json",
    ]);
    [array_job, merge_job]
}

fn merged(out: &Path) -> serde_json::Value {
    let file = out.join("merged.json");
    let text = std::fs::read_to_string(&file).unwrap_or_default();
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{}: not one JSON object ({e}): {text}", file.display()))
}

fn unsharded(args: &[&str]) -> serde_json::Value {
    let mut a = vec!["--quiet"];
    a.extend(args);
    a.push("--json");
    let out: Output = pathint(&a);
    json(&out)
}

#[test]
fn slurm_job_arrays_merge_into_the_unsharded_studies() {
    if let Some(why) = why_not() {
        if std::env::var_os("PATHINT_REQUIRE_SLURM").is_some() {
            panic!("the Slurm test cannot run here, and PATHINT_REQUIRE_SLURM is set: {why}");
        }
        eprintln!("the Slurm test did not run: {why} (set PATHINT_REQUIRE_SLURM to fail instead)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("pathint-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cluster = Cluster::start(&dir);
    let run: &[&str] = &[
        "run",
        "scenarios/delayed_choice.toml",
        "--episodes",
        "40",
        "--samples",
        "100",
    ];
    let sweep: &[&str] = &common::SMALL_SWEEP;
    let (run_out, sweep_out) = (dir.join("run"), dir.join("sweep"));
    let run_jobs = submit_study(&cluster, &run_out, 4, run);
    let sweep_jobs = submit_study(&cluster, &sweep_out, 4, sweep);
    // The unsharded studies, here, while the cluster works.
    let (run_whole, sweep_whole) = (unsharded(run), unsharded(sweep));
    cluster.wait(&[&run_jobs[1], &sweep_jobs[1]]);
    assert_same_but_timings(&run_whole, &merged(&run_out), "run");
    assert_eq!(run_whole["episodes"].as_array().unwrap().len(), 40);
    assert_eq!(sweep_whole, merged(&sweep_out), "sweep");

    // A shard that failed (its file gone): the status names it; run alone again with the same
    // N, it completes the study.
    let lost = run_out.join("shard-2.jsonl");
    std::fs::remove_file(&lost).unwrap();
    let files: Vec<String> = (0..4)
        .map(|k| {
            run_out
                .join(format!("shard-{k}.jsonl"))
                .display()
                .to_string()
        })
        .collect();
    let mut status_args = vec!["merge", "--status"];
    status_args.extend(files.iter().map(|s| s.as_str()));
    let status = pathint(&status_args);
    assert_eq!(status.status.code(), Some(2));
    assert!(
        text(&status.stdout)
            .lines()
            .any(|l| l.contains("2/4") && l.contains("missing")),
        "{}",
        text(&status.stdout)
    );
    std::fs::remove_file(run_out.join("merged.json")).unwrap();
    let mut again = vec![
        "--array=2".to_string(),
        format!("--output={}/again-%A_%a.log", dir.display()),
        "examples/slurm/study.sbatch".into(),
        "4".into(),
        run_out.display().to_string(),
    ];
    again.extend(run.iter().map(|s| s.to_string()));
    let again: Vec<&str> = again.iter().map(|s| s.as_str()).collect();
    let job = cluster.submit(&again);
    let merge_job = cluster.submit(&[
        &format!("--dependency=afterok:{job}"),
        &format!("--output={}/merged.json", run_out.display()),
        &format!("--error={}/merge-%j.log", dir.display()),
        "examples/slurm/merge.sbatch",
        "4",
        run_out.to_str().unwrap(),
        "--json",
    ]);
    cluster.wait(&[&merge_job]);
    assert_same_but_timings(&run_whole, &merged(&run_out), "run, shard 2 run again");
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
