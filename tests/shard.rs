//! Sharded studies: `--shard K/N --out FILE` runs a fixed share of a study's items with the
//! whole study's streams, and `pathint merge` makes the unsharded output of the partials,
//! every value equal but wall-clock timings; mismatched, missing, duplicate and incomplete
//! shards are refused with exit 2 and a message naming them.

mod common;

use common::{assert_same_but_timings, json, pathint};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A fresh folder for one test's files.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pathint-shard-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ok(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `args` as shards 0..n, each with `--shard K/n --out DIR/NAME-K.jsonl` (or, for a
/// figure, with `--out` as the partial), and returns the files.
fn shards(args: &[&str], n: usize, dir: &Path, name: &str, figure: bool) -> Vec<String> {
    (0..n)
        .map(|k| {
            let file = dir.join(format!("{name}-{n}-{k}.jsonl"));
            let file = file.to_str().unwrap().to_string();
            let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
            a.extend(["--shard".into(), format!("{k}/{n}")]);
            if !figure {
                a.extend(["--out".into(), file.clone()]);
            } else {
                let out = a.iter().position(|s| s == "--out").unwrap();
                a[out + 1] = file.clone();
            }
            let said = ok(&pathint(&a));
            assert!(said.contains(&format!("shard {k}/{n}")), "{said}");
            file
        })
        .collect()
}

fn merge(files: &[String], extra: &[&str]) -> std::process::Output {
    let mut a: Vec<&str> = vec!["--quiet", "merge"];
    a.extend(files.iter().map(|s| s.as_str()));
    a.extend(extra);
    pathint(&a)
}

/// Arm episodes (pooled replica worlds reused between episodes) and slit episodes with the
/// closed form's control as baseline: 1, 3 and 4 shards (4 shards of 6 episodes: shares of
/// one and two) merge into the unsharded run.
#[test]
fn run_shards_merge_into_the_unsharded_run() {
    let dir = folder("run");
    let studies: [&[&str]; 2] = [
        &[
            "--quiet",
            "run",
            "scenarios/arm_reach.toml",
            "--episodes",
            "6",
            "--samples",
            "16",
        ],
        &[
            "--quiet",
            "run",
            "scenarios/delayed_choice.toml",
            "--episodes",
            "6",
            "--samples",
            "50",
            "--compare",
            "exact",
        ],
    ];
    for (s, args) in studies.iter().enumerate() {
        let mut whole_args = args.to_vec();
        whole_args.push("--json");
        let whole = json(&pathint(&whole_args));
        for n in [1, 3, 4] {
            let files = shards(args, n, &dir, &format!("run{s}"), false);
            let merged = json(&merge(&files, &["--json"]));
            assert_same_but_timings(&whole, &merged, args[2]);
            // The readable report of the same study.
            let text = ok(&merge(&files, &[]));
            assert!(text.contains("episode"), "{text}");
        }
    }
}

/// Sweep values split 1, 3 and 4 ways (5 values) give the same rows, slopes and sign change,
/// and the same table.
#[test]
fn sweep_shards_merge_into_the_unsharded_sweep() {
    let dir = folder("sweep");
    let mut args = vec!["--quiet"];
    args.extend(common::SMALL_SWEEP);
    let table = dir.join("whole.csv");
    let mut whole_args = args.to_vec();
    whole_args.extend(["--json", "--table", table.to_str().unwrap()]);
    let whole = json(&pathint(&whole_args));
    assert!(whole["sign_change"].is_number(), "{whole}");
    let text = ok(&pathint(&args));
    for n in [1, 3, 4] {
        let files = shards(&args, n, &dir, "sweep", false);
        let merged_table = dir.join(format!("merged-{n}.csv"));
        let merged = json(&merge(
            &files,
            &["--json", "--table", merged_table.to_str().unwrap()],
        ));
        assert_eq!(whole, merged, "{n} shards");
        assert_eq!(
            std::fs::read_to_string(&table).unwrap(),
            std::fs::read_to_string(&merged_table).unwrap()
        );
        assert_eq!(text, ok(&merge(&files, &[])), "the readable report");
    }
}

/// A figure command's lines and picture against the merge's (each naming its own picture).
fn assert_same_figure(whole: (&str, &Path), merged: (&str, &Path), shards: usize) {
    let lines = |(text, picture): (&str, &Path)| text.replace(picture.to_str().unwrap(), "PICTURE");
    assert_eq!(
        lines(whole),
        lines(merged),
        "{shards} shards: the same lines"
    );
    assert_eq!(
        std::fs::read(whole.1).unwrap(),
        std::fs::read(merged.1).unwrap(),
        "{shards} shards: the same picture"
    );
}

/// Fig. 2's grid split 1, 3 and 4 ways: the same table, the same lines, the same picture.
#[test]
fn figure_slit_shards_merge_into_the_unsharded_figure() {
    let dir = folder("slit");
    let picture = dir.join("whole.svg");
    let table = dir.join("whole.json");
    let args = [
        "--quiet",
        "figure",
        "slit",
        "scenarios/double_slit.toml",
        "--out",
        "PICTURE",
        "--points",
        "9",
        "--samples",
        "100",
    ];
    let mut whole_args = args.to_vec();
    whole_args[5] = picture.to_str().unwrap();
    whole_args.extend(["--table", table.to_str().unwrap()]);
    let text = ok(&pathint(&whole_args));
    let rows: Value = serde_json::from_str(&std::fs::read_to_string(&table).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 9);
    for n in [1, 3, 4] {
        let files = shards(&args, n, &dir, "slit", true);
        let (p, t) = (
            dir.join(format!("m{n}.svg")),
            dir.join(format!("m{n}.json")),
        );
        let merged_text = ok(&merge(
            &files,
            &["--out", p.to_str().unwrap(), "--table", t.to_str().unwrap()],
        ));
        let merged_rows: Value =
            serde_json::from_str(&std::fs::read_to_string(&t).unwrap()).unwrap();
        assert_eq!(rows, merged_rows, "{n} shards");
        assert_same_figure((&text, &picture), (&merged_text, &p), n);
    }
}

/// The symmetry figure split by time to the wall, 1, 3 and 4 ways (3 times: one shard of 4
/// has none): the same picture and lines.
#[test]
fn figure_symmetry_shards_merge_into_the_unsharded_figure() {
    let dir = folder("symmetry");
    let picture = dir.join("whole.svg");
    let args = [
        "--quiet",
        "figure",
        "symmetry",
        "scenarios/delayed_choice.toml",
        "--out",
        "PICTURE",
        "--times",
        "2,1,0.5",
        "--points",
        "9",
        "--samples",
        "2000",
    ];
    let mut whole_args = args.to_vec();
    whole_args[5] = picture.to_str().unwrap();
    let text = ok(&pathint(&whole_args));
    for n in [1, 3, 4] {
        let files = shards(&args, n, &dir, "symmetry", true);
        let p = dir.join(format!("m{n}.svg"));
        let merged_text = ok(&merge(&files, &["--out", p.to_str().unwrap()]));
        assert_same_figure((&text, &picture), (&merged_text, &p), n);
    }
}

/// What `merge` refuses, with exit 2 and a message naming the shard or file and what is
/// wrong; `merge --status` lists the shards' states.
#[test]
fn mismatched_missing_duplicate_and_incomplete_shards_are_refused() {
    let dir = folder("refuse");
    let args = |seed: &'static str| {
        let mut a = vec!["--quiet"];
        a.extend(common::SMALL_SWEEP);
        a.extend(["--seed", seed]);
        a
    };
    let files = shards(&args("1"), 3, &dir, "a", false);
    let other_seed = shards(&args("2"), 3, &dir, "b", false);
    // The same scenario with one number changed.
    let edited = dir.join("edited.toml");
    let source = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/delayed_choice.toml"),
    )
    .unwrap();
    std::fs::write(&edited, source.replacen("seed = 1", "seed = 1 # edited", 1)).unwrap();
    let mut edited_args = args("1");
    edited_args[2] = edited.to_str().unwrap();
    let other_scenario = shards(&edited_args, 3, &dir, "c", false);
    // Another version and an interrupted shard, written by hand.
    let retag = |from: &str, to: &str, edit: &dyn Fn(String) -> String| {
        std::fs::write(to, edit(std::fs::read_to_string(from).unwrap())).unwrap();
        to.to_string()
    };
    let other_version = retag(
        &files[1],
        dir.join("version.jsonl").to_str().unwrap(),
        &|t| t.replacen(env!("CARGO_PKG_VERSION"), "0.0.0-other", 1),
    );
    // Partials of the same scenario text whose robot files (URDF, meshes) differed.
    let other_inputs = retag(
        &files[1],
        dir.join("inputs.jsonl").to_str().unwrap(),
        &|t| {
            t.replacen(
                "\"inputs_hash\":\"fnv1a64:",
                "\"inputs_hash\":\"fnv1a64:0",
                1,
            )
        },
    );
    assert_ne!(
        std::fs::read_to_string(&other_inputs).unwrap(),
        std::fs::read_to_string(&files[1]).unwrap()
    );
    let cut = retag(&files[1], dir.join("cut.jsonl").to_str().unwrap(), &|t| {
        let end = t.trim_end().rfind('\n').unwrap();
        t[..end + 1].to_string()
    });
    let not_partial = dir.join("scenario.jsonl");
    std::fs::write(&not_partial, "name = \"x\"\n").unwrap();

    let cases: Vec<(Vec<String>, &str, Vec<&str>)> = vec![
        (
            vec![files[0].clone(), files[2].clone()],
            "missing",
            vec!["missing shard 1/3"],
        ),
        (
            vec![
                files[0].clone(),
                files[1].clone(),
                files[1].clone(),
                files[2].clone(),
            ],
            "duplicate",
            vec!["shard 1/3 twice", &files[1]],
        ),
        (
            vec![files[0].clone(), other_seed[1].clone(), files[2].clone()],
            "another seed",
            vec![&other_seed[1], "`seed` is 2 there, 1 in the other"],
        ),
        (
            vec![
                files[0].clone(),
                other_scenario[1].clone(),
                files[2].clone(),
            ],
            "another scenario",
            vec![&other_scenario[1], "another scenario", "fnv1a64:"],
        ),
        (
            vec![files[0].clone(), other_version.clone(), files[2].clone()],
            "another version",
            vec![&other_version, "pathint 0.0.0-other"],
        ),
        (
            vec![files[0].clone(), other_inputs.clone(), files[2].clone()],
            "other robot files",
            vec![&other_inputs, "the files its scenario read"],
        ),
        (
            vec![files[0].clone(), cut.clone(), files[2].clone()],
            "an incomplete shard",
            vec![
                "shard 1/3",
                &cut,
                "incomplete",
                "failed or is still running",
            ],
        ),
        (
            vec![not_partial.to_str().unwrap().to_string()],
            "not a partial",
            vec!["is not a pathint partial result"],
        ),
    ];
    for (given, case, needles) in &cases {
        let out = merge(given, &["--json"]);
        let said = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{case}: {said}");
        assert!(!said.contains("panicked"), "{case}: {said}");
        for needle in needles {
            assert!(
                said.contains(needle),
                "{case}: expected {needle:?} in {said}"
            );
        }
    }
    // Options of another kind of study.
    let out = merge(&files, &["--out", "x.svg"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not for a `sweep` study"));

    // --status: every state, exit 2 until all are complete.
    let out = merge(&[files[0].clone(), cut.clone()], &["--status"]);
    let listed = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{listed}");
    let line = |k: usize| {
        listed
            .lines()
            .find(|l| l.contains(&format!("{k}/3")))
            .unwrap_or_default()
            .to_string()
    };
    assert!(
        line(0).contains("complete") && line(0).contains("1 of 1"),
        "{listed}"
    );
    assert!(
        line(1).contains("incomplete") && line(1).contains("2 of 2"),
        "{listed}"
    );
    assert!(line(2).contains("missing"), "{listed}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("2 of 3 shards not complete: 1/3, 2/3"));
    let out = merge(&files, &["--status"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains("all 3 shards complete"));

    // Bad --shard values name the rule.
    for (bad, needle) in [
        ("3/3", "below N = 3"),
        ("1/0", "at least 1"),
        ("a/b", "K/N"),
    ] {
        let mut a = args("1");
        a.extend(["--shard", bad, "--out", "/tmp/never.jsonl"]);
        let out = pathint(&a);
        assert_eq!(out.status.code(), Some(2), "{bad}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(needle),
            "{bad}"
        );
    }
    // A run shard refuses what cannot merge exactly.
    let out = pathint(&[
        "run",
        "scenarios/delayed_choice.toml",
        "--realtime",
        "--shard",
        "0/2",
        "--out",
        "/tmp/never.jsonl",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("wall clock"));
}

/// A URDF scenario's inputs are the files it read: the URDF, its SRDF and its meshes, each
/// once; their hash changes with any of their bytes (a copy of the URDF with one comment
/// more), not with their names (the same bytes at another path).
#[test]
fn a_scenario_lists_the_robot_files_it_read() {
    common::fetch_example_robot_data();
    let scenario = pathint::scenario::Scenario::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/panda_reach.toml"),
    )
    .unwrap();
    let names: Vec<String> = scenario
        .inputs
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names.first().map(String::as_str),
        Some("panda.urdf"),
        "{names:?}"
    );
    assert!(names.iter().any(|n| n == "panda.srdf"), "{names:?}");
    let meshes = names
        .iter()
        .filter(|n| n.ends_with(".stl") || n.ends_with(".dae") || n.ends_with(".obj"))
        .count();
    assert!(meshes >= 8, "{names:?}");
    let mut unique = scenario.inputs.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), scenario.inputs.len(), "each once");

    let dir = folder("inputs");
    let urdf = std::fs::read_to_string(&scenario.inputs[0]).unwrap();
    let (same, edited) = (dir.join("same.urdf"), dir.join("edited.urdf"));
    std::fs::write(&same, &urdf).unwrap();
    std::fs::write(&edited, format!("{urdf}<!-- edited -->\n")).unwrap();
    let with = |first: &Path| {
        let mut inputs = scenario.inputs.clone();
        inputs[0] = first.to_path_buf();
        pathint::shard::inputs_hash(&inputs)
    };
    let original = pathint::shard::inputs_hash(&scenario.inputs);
    assert_eq!(with(&same), original);
    assert_ne!(with(&edited), original);
}
