//! The library's rooms import downward only, and the library reads no environment variable.
//!
//! Reads the source of `crates/uoais/src` as text: a file belongs to the room of its first path
//! component (`modeling/fpn.rs` → `modeling`), and every `crate::<room>` path (also inside
//! `crate::{a, b::c}` groups) outside comments is an arrow to that room. An arrow must point to
//! a room listed before its own in [`LAYERS`]; a new room must be placed in the list.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Bottom to top: each room may use only the rooms before it.
const LAYERS: &[&str] = &[
    "util",
    "structures",
    "ops",
    "config",
    "checkpoint",
    "preprocess",
    "data",
    "modeling",
    "cgnet",
    "postprocess",
    "scene",
    "output",
    "predictor",
    "model_zoo",
    "eval",
    "synth",
    "train",
];

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/uoais/src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display())) {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The text without `//` comments (doc comments included); string literals are kept, which
/// is conservative: a `crate::x` inside a string would count as an arrow.
fn strip_comments(text: &str) -> String {
    text.lines().map(|l| l.find("//").map_or(l, |i| &l[..i])).collect::<Vec<_>>().join("\n")
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The rooms `text` refers to through `crate::`.
fn referenced_rooms(text: &str) -> BTreeSet<String> {
    let mut rooms = BTreeSet::new();
    for (i, _) in text.match_indices("crate::") {
        if i > 0 && text[..i].chars().next_back().is_some_and(is_ident) {
            continue; // e.g. `uoais_crate::`
        }
        let rest = &text[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let body = &group[..group.find('}').unwrap_or(group.len())];
            for item in body.split(',') {
                let name: String = item.trim().chars().take_while(|&c| is_ident(c)).collect();
                if !name.is_empty() {
                    rooms.insert(name);
                }
            }
        } else {
            let name: String = rest.chars().take_while(|&c| is_ident(c)).collect();
            rooms.insert(name);
        }
    }
    rooms
}

/// room → (referenced room → files that refer to it).
fn import_graph() -> BTreeMap<String, BTreeMap<String, BTreeSet<String>>> {
    let root = src_dir();
    let mut files = Vec::new();
    rust_files(&root, &mut files);
    assert!(files.len() > 50, "only {} source files under {}", files.len(), root.display());
    let mut graph: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(&root).unwrap();
        let first = rel.components().next().unwrap().as_os_str().to_string_lossy().to_string();
        let room = first.trim_end_matches(".rs").to_string();
        if room == "lib" {
            continue; // the crate root declares every room and re-exports the public face
        }
        let text = strip_comments(&std::fs::read_to_string(&f).unwrap());
        for target in referenced_rooms(&text) {
            if target != room {
                graph.entry(room.clone()).or_default().entry(target).or_default().insert(rel.display().to_string());
            }
        }
    }
    graph
}

#[test]
fn every_room_is_placed_in_the_layers() {
    let mut rooms = BTreeSet::new();
    for e in std::fs::read_dir(src_dir()).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        let room = name.trim_end_matches(".rs").to_string();
        if room != "lib" {
            rooms.insert(room);
        }
    }
    let placed: BTreeSet<String> = LAYERS.iter().map(|s| s.to_string()).collect();
    assert_eq!(rooms, placed, "the rooms of crates/uoais/src and LAYERS differ");
}

#[test]
fn imports_run_downward_only() {
    let rank = |r: &str| LAYERS.iter().position(|l| *l == r);
    let graph = import_graph();
    let mut upward = Vec::new();
    let mut arrows = 0;
    for (room, targets) in &graph {
        let from = rank(room).unwrap_or_else(|| panic!("room {room} is not in LAYERS"));
        for (target, files) in targets {
            let to = rank(target).unwrap_or_else(|| panic!("{room} refers to crate::{target}, which is not a room ({files:?})"));
            arrows += 1;
            if to >= from {
                upward.push(format!("{room} -> {target} in {files:?}"));
            }
        }
    }
    assert!(arrows > 20, "only {arrows} arrows found: the scan is broken");
    assert!(upward.is_empty(), "arrows that run up (or sideways) between rooms:\n{}", upward.join("\n"));
}

#[test]
fn the_scan_sees_grouped_and_plain_paths() {
    let text = "use crate::{ops::conv, structures};\nlet x = crate::config::presets::rgbd(); // crate::train\nmy_crate::eval";
    let got = referenced_rooms(&strip_comments(text));
    let want: BTreeSet<String> = ["ops", "structures", "config"].iter().map(|s| s.to_string()).collect();
    assert_eq!(got, want);
}

#[test]
fn the_library_reads_no_environment_variable() {
    let mut files = Vec::new();
    rust_files(&src_dir(), &mut files);
    let readers: Vec<String> = files
        .iter()
        .filter(|f| {
            let text = strip_comments(&std::fs::read_to_string(f).unwrap());
            text.contains("env::var") || text.contains("env::set_var") || text.contains("env!(\"UOAIS")
        })
        .map(|f| f.display().to_string())
        .collect();
    assert!(readers.is_empty(), "the library reads environment variables in {readers:?}: pass the choice in as a value");
}
