//! Property tests of the command line's own arguments: `estimate` with a time, a start, joint
//! values, a sample count, a thread count and a sampler drawn from values that break parsers
//! and numerics (NaN, infinities, negatives, zeros, huge and subnormal numbers, the last
//! instant before `t_f`, wrong arity, text). Whatever they are, the binary exits 0 with a JSON
//! estimate whose numbers are finite (or `"inf"` where every rollout died), or exits 2 with a
//! message: never a panic (101), never a signal. 1000 cases on each of the double slit and
//! the 7-dof arm (`PROPTEST_CASES` sets the number per test), about a quarter of them valid
//! throughout.

mod common;
use common::{cases, pathint, runner};
use proptest::prelude::*;

/// Numbers that break parsers and numerics, and times at and past the end.
const HOSTILE_NUMBERS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "-1",
    "-0",
    "1e308",
    "-1e308",
    "1e-320",
    "abc",
    "",
    "1.999999999",
    "2",
    "2.0000001",
    "0.999999999",
    "1",
];
/// Times inside both scenarios' horizons (the arm's ends at 1 s, the slit's at 2 s).
const TIMES: &[&str] = &["0", "0.2", "0.5", "0.9"];
const POSITIONS: &[&str] = &["0,0,0", "0,-3,0", "0,1.5,0", "0.5,6,0"];
const JOINTS: &[&str] = &[
    "joint1=0.3",
    "joint4=-1.5",
    "joint1=0,joint2=0.5",
    "joint7=3",
];
const COUNTS: &[&str] = &["1", "2", "7", "20"];
const HOSTILE_COUNTS: &[&str] = &[
    "0",
    "-3",
    "1e3",
    "abc",
    "",
    "1000000000000",
    "18446744073709551616",
];
const THREADS: &[&str] = &["1", "2", "3"];
const HOSTILE_THREADS: &[&str] = &["0", "100000", "-1", "abc"];
const SAMPLERS: &[&str] = &["naive", "nominal"];
const HOSTILE_SAMPLERS: &[&str] = &["nosuch", "", "NOMINAL"];

/// Absent, a valid value, or a hostile one (3 : 3 : 2), so that about a quarter of the cases
/// are valid throughout and reach an estimate.
fn option(
    valid: &'static [&'static str],
    hostile: impl Strategy<Value = String> + 'static,
) -> impl Strategy<Value = Option<String>> {
    prop_oneof![
        3 => Just(None),
        3 => prop::sample::select(valid).prop_map(|v| Some(v.to_string())),
        2 => hostile.prop_map(Some),
    ]
}

fn one_of(values: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop::sample::select(values).prop_map(String::from)
}

/// `X,Y,Z` of hostile numbers, or the wrong number of them.
fn hostile_triple() -> impl Strategy<Value = String> {
    prop::collection::vec(prop::sample::select(HOSTILE_NUMBERS), 1..5).prop_map(|v| v.join(","))
}

/// `NAME=VALUE,...` with the arm's joints, unknown ones, and broken pieces.
fn hostile_joints() -> impl Strategy<Value = String> {
    let piece = (
        prop::sample::select(&["joint1", "joint4", "nosuch", "", "joint1 "][..]),
        prop::sample::select(&["=", "", "=="][..]),
        prop::sample::select(HOSTILE_NUMBERS),
    )
        .prop_map(|(n, eq, v)| format!("{n}{eq}{v}"));
    prop::collection::vec(piece, 1..4).prop_map(|v| v.join(","))
}

/// What one run must be: exit 0 with a finite estimate, or exit 2 with a message. Returns
/// whether it estimated.
fn check(args: &[String]) -> Result<bool, TestCaseError> {
    let out = pathint(args);
    let err = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => {
            let v: serde_json::Value = serde_json::from_slice(&out.stdout)
                .map_err(|e| TestCaseError::fail(format!("{args:?}: not JSON ({e})")))?;
            for key in ["cost_to_go", "std_error", "ess", "alive_fraction"] {
                let ok = v[key].as_f64().is_some_and(f64::is_finite) || v[key] == "inf";
                prop_assert!(ok, "{:?}: {} = {}", args, key, v[key]);
            }
            for c in v["control"].as_array().into_iter().flatten() {
                prop_assert!(
                    c.as_f64().is_some_and(f64::is_finite),
                    "{:?}: control {}",
                    args,
                    c
                );
            }
            return Ok(true);
        }
        Some(2) => prop_assert!(
            err.contains("error"),
            "{:?}: exit 2 without a message: {}",
            args,
            err
        ),
        code => prop_assert!(false, "{:?}: exit {:?}: {}", args, code, err),
    }
    Ok(false)
}

fn estimates_never_panic(scenario: &'static str, arm: bool, cases: u32) {
    let mut runner = runner(cases);
    let estimated = std::sync::atomic::AtomicU32::new(0);
    let strategy = (
        option(TIMES, one_of(HOSTILE_NUMBERS)),
        option(POSITIONS, hostile_triple()),
        option(JOINTS, hostile_joints()),
        option(COUNTS, one_of(HOSTILE_COUNTS)),
        option(THREADS, one_of(HOSTILE_THREADS)),
        option(SAMPLERS, one_of(HOSTILE_SAMPLERS)),
    );
    runner
        .run(&strategy, |(time, start, q, samples, threads, sampler)| {
            let mut args: Vec<String> = ["estimate", scenario, "--json", "--quiet"]
                .map(String::from)
                .to_vec();
            // The default sampler's cold mode search takes a second: a few samples of the
            // plain ones keep 2000 cases within a minute.
            args.extend(["--sampler".into(), sampler.unwrap_or("nominal".into())]);
            args.extend(["--samples".into(), samples.unwrap_or("8".into())]);
            let options = [
                ("--time", time),
                ("--threads", threads),
                (
                    if arm { "--q" } else { "--start" },
                    if arm { q } else { start },
                ),
            ];
            for (flag, value) in options {
                if let Some(v) = value {
                    args.push(format!("{flag}={v}"));
                }
            }
            if check(&args)? {
                estimated.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            Ok(())
        })
        .unwrap();
    let estimated = estimated.into_inner();
    eprintln!("{scenario}: {cases} cases, {estimated} of them estimated");
    // The arguments are drawn so that a fair share are valid: the estimates are reached.
    assert!(
        estimated >= cases / 10,
        "only {estimated} of {cases} cases got past the arguments"
    );
}

#[test]
fn slit_estimates_take_any_arguments() {
    estimates_never_panic("scenarios/double_slit.toml", false, cases(1000));
}

#[test]
fn arm_estimates_take_any_arguments() {
    estimates_never_panic("scenarios/arm_reach.toml", true, cases(1000));
}
