//! The library's modules form no cycle: every file's `crate::` and `super::` paths point one
//! way down, so each module can be read (and tested) with only what lies below it.
//!
//! A module is a file (`src/a/b.rs` or `src/a/b/mod.rs` is `a::b`). A path `crate::a::b::X`
//! used in a file is an edge to the longest module it names (`a::b`, or `a` when `b` is an
//! item of `a`); `super::X` is resolved from the file's parent. A parent's own declarations
//! of its children (`mod b; pub use b::X;`) are its interface, not a dependency, and the
//! files' `#[cfg(test)]` modules are left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Module path (`""` for the crate root) to its source text.
fn modules(root: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("readable source folder") {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                // `src/bin`: the command line, a user of the library.
                if path != root.join("bin") {
                    stack.push(path);
                }
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let relative = path.strip_prefix(root).expect("under the root");
            let mut parts: Vec<String> = relative
                .with_extension("")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if parts.last().is_some_and(|p| p == "mod") {
                parts.pop();
            }
            if parts == ["lib"] {
                parts.clear();
            }
            let text = std::fs::read_to_string(&path).expect("readable source file");
            out.insert(parts.join("::"), text);
        }
    }
    out
}

/// The text without line comments and without its `#[cfg(test)] mod tests { ... }` block.
fn code(text: &str) -> String {
    let without_tests = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    without_tests
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The paths (`a::b::X`, braces expanded one level) that follow `prefix` in `code`.
fn paths_after(code: &str, prefix: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let end = rest
            .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
            .unwrap_or(rest.len());
        let base = rest[..end].trim_end_matches(':').to_string();
        if rest[end..].starts_with('{') && rest[..end].ends_with("::") {
            let close = rest[end..].find('}').map_or(rest.len(), |j| end + j);
            for item in rest[end + 1..close].split(',') {
                let name = item.split_whitespace().next().unwrap_or("");
                let name = name.split("::").next().unwrap_or("");
                if !name.is_empty() {
                    out.push(format!("{base}::{name}"));
                }
            }
        } else {
            out.push(base);
        }
    }
    out
}

/// Each module's edges to the other modules it uses.
fn edges(modules: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let resolve = |path: &str| -> Option<String> {
        let parts: Vec<&str> = path.split("::").filter(|p| !p.is_empty()).collect();
        (1..=parts.len())
            .rev()
            .map(|n| parts[..n].join("::"))
            .find(|m| modules.contains_key(m))
    };
    modules
        .iter()
        .map(|(name, text)| {
            let code = code(text);
            let parent = name.rsplit_once("::").map_or("", |(p, _)| p);
            let mut targets: Vec<String> = paths_after(&code, "crate::")
                .iter()
                .filter_map(|p| resolve(p))
                .collect();
            targets.extend(
                paths_after(&code, "super::")
                    .iter()
                    .filter_map(|p| resolve(&format!("{parent}::{p}")))
                    .filter(|t| t != parent),
            );
            let targets = targets.into_iter().filter(|t| t != name).collect();
            (name.clone(), targets)
        })
        .collect()
}

/// The cycles: strongly connected sets of more than one module (Tarjan's algorithm).
fn cycles(edges: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct Search<'a> {
        edges: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        found: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut Search<'a>, v: &'a str) {
        let i = s.index.len();
        s.index.insert(v, i);
        s.low.insert(v, i);
        s.stack.push(v);
        for w in &s.edges[v] {
            let w = w.as_str();
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if s.stack.contains(&w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut set = Vec::new();
            while let Some(w) = s.stack.pop() {
                set.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if set.len() > 1 {
                set.sort();
                s.found.push(set);
            }
        }
    }
    let mut search = Search {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        found: Vec::new(),
    };
    for v in edges.keys() {
        if !search.index.contains_key(v.as_str()) {
            visit(&mut search, v);
        }
    }
    search.found
}

#[test]
fn the_library_modules_form_no_cycle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let modules = modules(&src);
    assert!(modules.len() > 30, "found {} modules", modules.len());
    let edges = edges(&modules);
    let found = cycles(&edges);
    let described: Vec<String> = found
        .iter()
        .map(|set| {
            let lines: Vec<String> = set
                .iter()
                .map(|m| {
                    let inside: Vec<&String> =
                        edges[m].iter().filter(|t| set.contains(t)).collect();
                    format!("  {m} -> {inside:?}")
                })
                .collect();
            lines.join("\n")
        })
        .collect();
    assert!(found.is_empty(), "module cycles:\n{}", described.join("\n"));
}

/// The check finds a cycle once one is added: the real tree with `plant` made to use
/// `rollout` (which uses `plant`), and a three-file ring through `super::`.
#[test]
fn an_added_cycle_is_found() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut modules = modules(&src);
    modules
        .get_mut("plant")
        .expect("a plant module")
        .push_str("\nuse crate::rollout::Rollout;\n");
    let found = cycles(&edges(&modules));
    assert!(
        found
            .iter()
            .any(|c| c.contains(&"plant".to_string()) && c.contains(&"rollout".to_string())),
        "{found:?}"
    );

    let ring: BTreeMap<String, String> = [
        ("", "pub mod a;"),
        ("a", "mod x; mod y; mod z;"),
        ("a::x", "use super::y::Y; pub struct X;"),
        ("a::y", "use super::z::Z; pub struct Y;"),
        ("a::z", "use crate::a::x::X; pub struct Z;"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    assert_eq!(
        cycles(&edges(&ring)),
        vec![vec!["a::x".to_string(), "a::y".into(), "a::z".into()]]
    );
}
