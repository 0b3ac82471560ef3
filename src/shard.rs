//! Studies split over machines: shard `K/N` of a study takes its fixed share of the study's
//! work items (episodes, sweep values, grid points) with the seeds and streams of the whole
//! study, and writes them as a partial result; [`gather`] checks that a set of partials is one
//! study, whole, and hands back its items in order, from which the unsharded output is made
//! again exactly.
//!
//! A partial result is JSON lines (one JSON object per line, readable by `jq`, pandas'
//! `read_json(lines=True)` or any JSON reader, and appendable while the shard runs):
//! - first, the header ([`Header`]): what study this is and which shard;
//! - then one line per item, `{"item": I, "value": ...}`, `I` the item's index in the whole
//!   study;
//! - last, `{"end": {"items": COUNT}}`, written when the shard has finished. A file without
//!   it is of a shard that failed or is still running.

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The format tag of a partial result's header.
pub const FORMAT: &str = "pathint-partial/1";

/// Shard `index` of `count` (0-based, as Slurm's `SLURM_ARRAY_TASK_ID` of `--array=0-(N-1)`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which shard, from 0.
    pub index: usize,
    /// How many.
    pub count: usize,
}

impl Shard {
    /// The whole study as one shard.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Reads `K/N` (`0 <= K < N`).
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |why: &str| Error::input(format!("--shard {text}: {why}"));
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| bad("expected K/N, e.g. 0/4 (shard K of N, K from 0 to N-1)"))?;
        let parse = |s: &str| s.trim().parse::<usize>();
        let (index, count) = match (parse(k), parse(n)) {
            (Ok(k), Ok(n)) => (k, n),
            _ => return Err(bad("K and N must be whole numbers, e.g. 0/4")),
        };
        if count == 0 {
            return Err(bad("N must be at least 1"));
        }
        if index >= count {
            return Err(bad(&format!(
                "K counts from 0, so it must be below N = {count} (Slurm: --array=0-{})",
                count - 1
            )));
        }
        Ok(Self { index, count })
    }

    /// This shard's items of a study of `total`: a contiguous block, the blocks' sizes
    /// differing by at most one.
    pub fn share(&self, total: usize) -> Range<usize> {
        self.index * total / self.count..(self.index + 1) * total / self.count
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What study a partial result belongs to, and which share of it it holds. Two partials are
/// of one study when everything here but `shard.index` agrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`FORMAT`].
    pub format: String,
    /// The pathint version that wrote it.
    pub version: String,
    /// The command (`run`, `sweep`, `figure slit`).
    pub command: String,
    /// The scenario file as given on the command line.
    pub scenario: String,
    /// [`content_hash`] of the scenario file.
    pub scenario_hash: String,
    /// [`inputs_hash`] of the files the scenario read besides itself (URDF, SRDF, meshes;
    /// [`crate::scenario::Scenario::inputs`]), their bytes in turn: partials
    /// made from different robot files do not merge. Empty in partials written before it.
    #[serde(default)]
    pub inputs_hash: String,
    /// Every setting the results depend on (seeds, sample counts, grids, overrides), and
    /// what the merged report needs to be made (the command's own structure).
    pub settings: serde_json::Value,
    /// Which shard.
    pub shard: Shard,
    /// Items in the whole study.
    pub items: usize,
}

impl Header {
    /// A header for shard `shard` of a study of `items` items.
    pub fn new(
        command: &str,
        scenario: &Path,
        scenario_text: &str,
        inputs: &[PathBuf],
        settings: serde_json::Value,
        shard: Shard,
        items: usize,
    ) -> Self {
        Self {
            format: FORMAT.into(),
            version: build_version(),
            command: command.into(),
            scenario: scenario.display().to_string(),
            scenario_hash: content_hash(scenario_text.as_bytes()),
            inputs_hash: inputs_hash(inputs),
            settings,
            shard,
            items,
        }
    }
}

/// The crate's version and the commit it was built from (`0.1.0+1a2b3c4d5e6f`, `-dirty`
/// with uncommitted changes, `+unknown` outside a git checkout; build.rs): every commit has
/// the same package version, and partials of different code must not merge.
pub fn build_version() -> String {
    format!("{}+{}", env!("CARGO_PKG_VERSION"), env!("PATHINT_BUILD"))
}

/// [`content_hash`] of each file's bytes in turn, not their names (a study's shards may run
/// from checkouts at different paths); a file that cannot be read counts as `unreadable`.
pub fn inputs_hash(inputs: &[PathBuf]) -> String {
    let mut bytes = Vec::new();
    for path in inputs {
        match std::fs::read(path) {
            Ok(content) => bytes.extend_from_slice(&content),
            Err(_) => bytes.extend_from_slice(b"unreadable"),
        }
        bytes.push(0);
    }
    content_hash(&bytes)
}

/// FNV-1a (64 bits) of `bytes`, as `fnv1a64:` and 16 hex digits: tells one scenario file's
/// content from another's (not a cryptographic hash).
pub fn content_hash(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("fnv1a64:{h:016x}")
}

/// Writes a partial result as its shard goes: the header at once (so that `merge --status`
/// sees the shard started), the items, and the end line.
pub struct PartialWriter {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    items: usize,
}

impl PartialWriter {
    /// Creates (or truncates) `path`, which must end in `.jsonl`, and writes the header.
    pub fn create(path: &Path, header: &Header) -> Result<Self> {
        if path.extension().and_then(|e| e.to_str()) != Some("jsonl") {
            return Err(Error::input(format!(
                "--out {}: a partial result is JSON lines and its name must end in .jsonl",
                path.display()
            )));
        }
        let file = std::fs::File::create(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut w = Self {
            path: path.to_path_buf(),
            file: std::io::BufWriter::new(file),
            items: 0,
        };
        w.line(&serde_json::to_value(header).expect("headers serialise"))?;
        Ok(w)
    }

    /// Writes item `index` (its index in the whole study).
    pub fn item<T: Serialize>(&mut self, index: usize, value: &T) -> Result<()> {
        let value = serde_json::to_value(value).expect("items serialise");
        self.items += 1;
        self.line(&serde_json::json!({ "item": index, "value": value }))
    }

    /// Writes the end line: the shard is complete.
    pub fn finish(mut self) -> Result<()> {
        let items = self.items;
        self.line(&serde_json::json!({ "end": { "items": items } }))
    }

    fn line(&mut self, value: &serde_json::Value) -> Result<()> {
        let io = |source| Error::Io {
            path: self.path.clone(),
            source,
        };
        serde_json::to_writer(&mut self.file, value).map_err(|e| io(e.into()))?;
        self.file.write_all(b"\n").map_err(io)?;
        self.file.flush().map_err(io)
    }
}

/// One partial result as read.
#[derive(Debug)]
pub struct Partial {
    /// The file.
    pub path: PathBuf,
    /// Its header.
    pub header: Header,
    /// Its items: (index in the study, value), in file order.
    pub items: Vec<(usize, serde_json::Value)>,
    /// The end line was there (the shard finished).
    pub complete: bool,
}

/// Reads a partial result. A file that is not one, or a line that does not parse, is an
/// error naming the file (and line); a missing end line is not (see [`Partial::complete`]).
pub fn read(path: &Path) -> Result<Partial> {
    let file = std::fs::File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = std::io::BufReader::new(file).lines().enumerate();
    let not_partial = |why: String| {
        Error::input(format!(
            "{} is not a pathint partial result (a file written by `--shard K/N --out FILE`): \
             {why}",
            path.display()
        ))
    };
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let first = match lines.next() {
        Some((_, line)) => line.map_err(io)?,
        None => return Err(not_partial("it is empty".into())),
    };
    let header: Header = serde_json::from_str::<serde_json::Value>(&first)
        .ok()
        .filter(|v| v.get("format").and_then(|f| f.as_str()) == Some(FORMAT))
        .ok_or_else(|| not_partial(format!("its first line is not a {FORMAT} header")))
        .and_then(|v| {
            serde_json::from_value(v).map_err(|e| not_partial(format!("its header: {e}")))
        })?;
    let mut partial = Partial {
        path: path.to_path_buf(),
        header,
        items: Vec::new(),
        complete: false,
    };
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Line {
        Item {
            item: usize,
            value: serde_json::Value,
        },
        End {
            end: End,
        },
    }
    #[derive(Deserialize)]
    struct End {
        items: usize,
    }
    for (n, line) in lines {
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        if partial.complete {
            return Err(not_partial(format!("line {} follows the end line", n + 1)));
        }
        match serde_json::from_str::<Line>(&line) {
            Ok(Line::Item { item, value }) => partial.items.push((item, value)),
            Ok(Line::End { end }) if end.items == partial.items.len() => partial.complete = true,
            Ok(Line::End { end }) => {
                return Err(not_partial(format!(
                    "its end line counts {} items, the file has {}",
                    end.items,
                    partial.items.len()
                )));
            }
            // A shard killed mid-write leaves a cut last line: the shard is incomplete.
            Err(_) => break,
        }
    }
    Ok(partial)
}

/// A whole study, gathered from its partial results.
#[derive(Debug)]
pub struct Study {
    /// The study's header (that of shard 0).
    pub header: Header,
    items: Vec<serde_json::Value>,
}

impl Study {
    /// Every item, in the study's order, as `T`.
    pub fn items<T: DeserializeOwned>(&self) -> Result<Vec<T>> {
        self.items
            .iter()
            .enumerate()
            .map(|(i, v)| {
                T::deserialize(v).map_err(|e| {
                    Error::input(format!("item {i} of the study does not read back: {e}"))
                })
            })
            .collect()
    }

    /// The study's settings as `T` (the command's own structure).
    pub fn settings<T: DeserializeOwned>(&self) -> Result<T> {
        T::deserialize(&self.header.settings).map_err(|e| {
            Error::input(format!(
                "the partial results' settings are not those of `{}`: {e}",
                self.header.command
            ))
        })
    }
}

/// Reads partial results and checks they are every shard of one study, once each and
/// complete; the items come back in the study's order. Any mismatch is an input error that
/// names the file and what differs.
pub fn gather(paths: &[PathBuf]) -> Result<Study> {
    let mut partials = paths.iter().map(|p| read(p)).collect::<Result<Vec<_>>>()?;
    let slots = one_study(&partials)?;
    let (n, total) = (partials[0].header.shard.count, partials[0].header.items);
    let missing: Vec<String> = (0..n)
        .filter(|&k| slots[k].is_none())
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(Error::input(format!(
            "missing shard{} {} of the {n} (run {} again with --shard K/{n}, or see \
             `pathint merge --status`)",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            if missing.len() > 1 { "them" } else { "it" },
        )));
    }
    let mut items: Vec<Option<serde_json::Value>> = vec![None; total];
    for k in 0..n {
        let p = &mut partials[slots[k].expect("checked above")];
        let share = p.header.shard.share(p.header.items);
        if !p.complete {
            return Err(Error::input(format!(
                "shard {} ({}) is incomplete: {} of its {} items and no end line; it failed \
                 or is still running (run it again)",
                p.header.shard,
                p.path.display(),
                p.items.len(),
                share.len()
            )));
        }
        // The items move into the study: a study's partials can be large.
        for (i, value) in std::mem::take(&mut p.items) {
            if !share.contains(&i) || items[i].is_some() {
                return Err(Error::input(format!(
                    "shard {} ({}) holds item {i}, which is {} (its share is items {} to {})",
                    p.header.shard,
                    p.path.display(),
                    if share.contains(&i) {
                        "there twice"
                    } else {
                        "not its own"
                    },
                    share.start,
                    share.end.saturating_sub(1)
                )));
            }
            items[i] = Some(value);
        }
        if let Some(i) = share.clone().find(|&i| items[i].is_none()) {
            return Err(Error::input(format!(
                "shard {} ({}) lacks item {i} of its share",
                p.header.shard,
                p.path.display()
            )));
        }
    }
    Ok(Study {
        header: partials[slots[0].expect("checked above")].header.clone(),
        items: items
            .into_iter()
            .map(|v| v.expect("every share checked"))
            .collect(),
    })
}

/// Checks the partials are of one study; returns, for each shard index, which partial holds it.
fn one_study(partials: &[Partial]) -> Result<Vec<Option<usize>>> {
    let Some(first) = partials.first() else {
        return Err(Error::input(
            "no partial results given (the files written by --shard K/N --out FILE)",
        ));
    };
    let reference = &first.header;
    let mut slots: Vec<Option<usize>> = vec![None; reference.shard.count];
    for (j, p) in partials.iter().enumerate() {
        if let Some(why) = mismatch(reference, &p.header) {
            return Err(Error::input(format!(
                "{} is not of the same study as {}: {why}",
                p.path.display(),
                first.path.display()
            )));
        }
        let k = p.header.shard.index;
        if let Some(i) = slots[k] {
            return Err(Error::input(format!(
                "shard {} twice: {} and {}",
                p.header.shard,
                partials[i].path.display(),
                p.path.display()
            )));
        }
        slots[k] = Some(j);
    }
    Ok(slots)
}

/// What makes `other` a partial of another study than `reference`'s, if anything.
fn mismatch(reference: &Header, other: &Header) -> Option<String> {
    let (a, b) = (reference, other);
    if a.version != b.version {
        return Some(format!(
            "it was written by pathint {}, the other by pathint {}",
            b.version, a.version
        ));
    }
    if a.command != b.command {
        return Some(format!(
            "it is of `{}`, the other of `{}`",
            b.command, a.command
        ));
    }
    if a.scenario_hash != b.scenario_hash {
        return Some(format!(
            "another scenario: {} ({}), the other {} ({})",
            b.scenario, b.scenario_hash, a.scenario, a.scenario_hash
        ));
    }
    if a.inputs_hash != b.inputs_hash {
        return Some(format!(
            "the files its scenario read (URDF, SRDF, meshes) differ from the other's ({}, the \
             other {})",
            b.inputs_hash, a.inputs_hash
        ));
    }
    if a.settings != b.settings {
        return Some(settings_difference(&a.settings, &b.settings));
    }
    if a.shard.count != b.shard.count {
        return Some(format!(
            "it is one of {} shards, the other one of {}",
            b.shard.count, a.shard.count
        ));
    }
    if a.items != b.items {
        return Some(format!(
            "its study has {} items, the other's {}",
            b.items, a.items
        ));
    }
    None
}

/// Names the first setting that differs.
fn settings_difference(a: &serde_json::Value, b: &serde_json::Value) -> String {
    if let (Some(a), Some(b)) = (a.as_object(), b.as_object()) {
        let keys = a.keys().chain(b.keys().filter(|k| !a.contains_key(*k)));
        for key in keys {
            let (x, y) = (a.get(key), b.get(key));
            if x != y {
                let show = |v: Option<&serde_json::Value>| {
                    v.map_or("absent".to_string(), |v| v.to_string())
                };
                return format!(
                    "other settings: `{key}` is {} there, {} in the other",
                    show(y),
                    show(x)
                );
            }
        }
    }
    "other settings".into()
}

/// One line of `merge --status`.
#[derive(Debug, Serialize)]
pub struct ShardStatus {
    /// `K/N`.
    pub shard: String,
    /// `complete`, `incomplete` (failed or still running), `missing` or `duplicate`.
    pub state: &'static str,
    /// Items written, of its share.
    pub items: usize,
    /// Its share's size.
    pub share: usize,
    /// The file(s) that hold it.
    pub files: Vec<PathBuf>,
}

/// Where a sharded study stands: each shard's state, in order. Files that do not exist are
/// left out (their shards show as missing, unless another file holds them); files that do
/// not read as partials, or are of another study than the first, are an error naming them.
pub fn status(paths: &[PathBuf]) -> Result<Vec<ShardStatus>> {
    let partials = paths
        .iter()
        .filter(|p| p.exists())
        .map(|p| read(p))
        .collect::<Result<Vec<_>>>()?;
    let Some(first) = partials.first() else {
        return Err(Error::input(format!(
            "none of the {} file(s) given exists: no shard has started",
            paths.len()
        )));
    };
    let reference = &first.header;
    for p in &partials {
        if let Some(why) = mismatch(reference, &p.header) {
            return Err(Error::input(format!(
                "{} is not of the same study as {}: {why}",
                p.path.display(),
                first.path.display()
            )));
        }
    }
    let n = reference.shard.count;
    Ok((0..n)
        .map(|k| {
            let holders: Vec<&Partial> = partials
                .iter()
                .filter(|p| p.header.shard.index == k)
                .collect();
            let share = Shard { index: k, count: n }.share(reference.items).len();
            let state = match holders.as_slice() {
                [] => "missing",
                [p] if p.complete => "complete",
                [_] => "incomplete",
                _ => "duplicate",
            };
            ShardStatus {
                shard: format!("{k}/{n}"),
                state,
                items: holders.iter().map(|p| p.items.len()).max().unwrap_or(0),
                share,
                files: holders.iter().map(|p| p.path.clone()).collect(),
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_cover_the_study_once_in_order() {
        for total in [0, 1, 5, 40, 41] {
            for n in 1..=7 {
                let mut next = 0;
                for k in 0..n {
                    let s = Shard { index: k, count: n }.share(total);
                    assert_eq!(s.start, next);
                    assert!(s.len() == total / n || s.len() == total / n + 1);
                    next = s.end;
                }
                assert_eq!(next, total);
            }
        }
    }

    #[test]
    fn shard_names_are_read_and_checked() {
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        for bad in ["4/4", "1/0", "x/2", "3", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        assert!(
            Shard::parse("4/4")
                .unwrap_err()
                .to_string()
                .contains("--array=0-3")
        );
    }

    #[test]
    fn the_hash_is_fnv1a() {
        // The published FNV-1a 64 test vectors.
        assert_eq!(content_hash(b""), "fnv1a64:cbf29ce484222325");
        assert_eq!(content_hash(b"a"), "fnv1a64:af63dc4c8601ec8c");
        assert_eq!(content_hash(b"foobar"), "fnv1a64:85944171f73967e8");
    }
}
