//! detectron2-style YAML files as a flat `KEY.SUB.KEY -> value` map, with `_BASE_` inheritance.
//!
//! Semantics follow yacs/detectron2: a later duplicate key in one mapping replaces the earlier
//! one (PyYAML behaviour; the official depth config repeats `MODEL.RESNETS`), a file's keys
//! override its `_BASE_`'s, and top-level string values that are Python literals (`(640, 480)`)
//! are decoded as yacs does with `literal_eval`.

use super::py_literal;
use anyhow::{bail, Context, Result};
use serde::de::{Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// A YAML (or Python literal) value.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Seq(Vec<Node>),
    /// Entries in file order; duplicates kept here, resolved (last wins) when flattened.
    Map(Vec<(String, Node)>),
}

impl Node {
    /// Short description for error messages.
    pub fn describe(&self) -> String {
        match self {
            Node::Null => "null".into(),
            Node::Bool(b) => format!("the bool {b}"),
            Node::Int(i) => format!("the integer {i}"),
            Node::Float(f) => format!("the float {f}"),
            // A whole non-YAML file parses as one string: quote only its start.
            Node::Str(s) if s.chars().count() > 60 => format!("the string {:?}… ({} characters)", s.chars().take(60).collect::<String>(), s.chars().count()),
            Node::Str(s) => format!("the string {s:?}"),
            Node::Seq(v) => format!("a list of {} items", v.len()),
            Node::Map(_) => "a mapping".into(),
        }
    }
}

struct NodeVisitor;

impl<'de> Visitor<'de> for NodeVisitor {
    type Value = Node;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a YAML value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Node, E> {
        Ok(Node::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Node, E> {
        Ok(Node::Int(v))
    }
    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Node, E> {
        i64::try_from(v).map(Node::Int).map_err(|_| E::custom(format!("integer {v} is too large")))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Node, E> {
        Ok(Node::Float(v))
    }
    fn visit_str<E>(self, v: &str) -> Result<Node, E> {
        Ok(Node::Str(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> Result<Node, E> {
        Ok(Node::Str(v))
    }
    fn visit_unit<E>(self) -> Result<Node, E> {
        Ok(Node::Null)
    }
    fn visit_none<E>(self) -> Result<Node, E> {
        Ok(Node::Null)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Node, D::Error> {
        Node::deserialize(d)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
        let mut items = Vec::new();
        while let Some(n) = seq.next_element::<Node>()? {
            items.push(n);
        }
        Ok(Node::Seq(items))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
        let mut items = Vec::new();
        while let Some((k, v)) = map.next_entry::<Node, Node>()? {
            let key = match k {
                Node::Str(s) => s,
                Node::Int(i) => i.to_string(),
                Node::Bool(b) => if b { "True" } else { "False" }.to_string(),
                other => return Err(serde::de::Error::custom(format!("mapping key {} is not a scalar", other.describe()))),
            };
            items.push((key, v));
        }
        Ok(Node::Map(items))
    }
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Node, D::Error> {
        d.deserialize_any(NodeVisitor)
    }
}

/// A merged config: every leaf under its dotted key, with the file that set it.
#[derive(Debug, Default)]
pub struct FlatConfig {
    pub values: BTreeMap<String, (Node, PathBuf)>,
    /// The file that was asked for (for messages).
    pub path: PathBuf,
}

impl FlatConfig {
    pub fn get(&self, key: &str) -> Option<&(Node, PathBuf)> {
        self.values.get(key)
    }
}

/// `_BASE_` chains longer than this are taken for cycles.
const MAX_BASE_DEPTH: usize = 16;

pub fn load_flat(path: &Path) -> Result<FlatConfig> {
    let mut flat = FlatConfig { values: BTreeMap::new(), path: path.to_path_buf() };
    merge_file(path, &mut flat, 0)?;
    Ok(flat)
}

/// A config held in memory (a model shipped inside the binary); `label` names it in messages
/// and is the folder `_BASE_` paths are relative to.
pub fn load_flat_text(text: &str, label: &Path) -> Result<FlatConfig> {
    let mut flat = FlatConfig { values: BTreeMap::new(), path: label.to_path_buf() };
    merge_text(text, label, &mut flat, 0)?;
    Ok(flat)
}

fn merge_file(path: &Path, flat: &mut FlatConfig, depth: usize) -> Result<()> {
    if depth > MAX_BASE_DEPTH {
        bail!("{}: _BASE_ chain deeper than {MAX_BASE_DEPTH} files (a cycle?)", path.display());
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
    merge_text(&text, path, flat, depth)
}

fn merge_text(text: &str, path: &Path, flat: &mut FlatConfig, depth: usize) -> Result<()> {
    let root: Node = serde_yaml::from_str(text).with_context(|| format!("{}: malformed YAML", path.display()))?;
    let entries = match root {
        Node::Map(e) if !e.is_empty() => e,
        Node::Null | Node::Map(_) => bail!(
            "{}: the config file is empty; give the keys to change (e.g. `MODEL: {{WEIGHTS: model_final.pth}}`) \
             or a preset name (rgbd, depth) instead of a file",
            path.display()
        ),
        other => bail!("{}: the top level is {}, not a mapping", path.display(), other.describe()),
    };
    let entries = last_wins(entries);
    if let Some((_, base)) = entries.iter().find(|(k, _)| k == "_BASE_") {
        let Node::Str(base) = base else { bail!("{}: _BASE_ must be a file name, found {}", path.display(), base.describe()) };
        if base.contains("://") {
            bail!("{}: _BASE_ {base:?} names a remote/model-zoo config; only relative or absolute paths are supported", path.display());
        }
        let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
        merge_file(&base_path, flat, depth + 1).with_context(|| format!("in _BASE_ of {}", path.display()))?;
    }
    for (k, v) in entries.into_iter().filter(|(k, _)| k != "_BASE_") {
        flatten(&k, v, path, flat);
    }
    Ok(())
}

fn last_wins(entries: Vec<(String, Node)>) -> Vec<(String, Node)> {
    let mut out: Vec<(String, Node)> = Vec::with_capacity(entries.len());
    for (k, v) in entries {
        out.retain(|(old, _)| *old != k);
        out.push((k, v));
    }
    out
}

fn flatten(prefix: &str, node: Node, file: &Path, flat: &mut FlatConfig) {
    match node {
        Node::Map(entries) => {
            // Nested mappings merge key by key into what a base file set (yacs merge semantics).
            for (k, v) in last_wins(entries) {
                flatten(&format!("{prefix}.{k}"), v, file, flat);
            }
        }
        Node::Str(s) => {
            let v = py_literal::parse(&s).unwrap_or(Node::Str(s));
            flat.values.insert(prefix.to_string(), (v, file.to_path_buf()));
        }
        leaf => {
            flat.values.insert(prefix.to_string(), (leaf, file.to_path_buf()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicate_keys_last_wins_and_literals_decode() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.yaml");
        std::fs::write(&p, "A:\n  X: 1\n  Y: 2\nA:\n  X: 3\nB: (640, 480)\nC: \"name\"\nD: [\"(1, 2)\"]\n").unwrap();
        let f = load_flat(&p).unwrap();
        assert_eq!(f.get("A.X").map(|v| &v.0), Some(&Node::Int(3)));
        assert!(f.get("A.Y").is_none(), "a repeated mapping replaces the earlier one");
        assert_eq!(f.get("B").map(|v| &v.0), Some(&Node::Seq(vec![Node::Int(640), Node::Int(480)])));
        assert_eq!(f.get("C").map(|v| &v.0), Some(&Node::Str("name".into())));
        assert_eq!(f.get("D").map(|v| &v.0), Some(&Node::Seq(vec![Node::Str("(1, 2)".into())])));
    }

    #[test]
    fn base_files_are_merged_under_the_child() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("base.yaml"), "A:\n  X: 1\n  Y: 2\nZ: 5\n").unwrap();
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        std::fs::write(dir.path().join("sub/child.yaml"), "_BASE_: ../base.yaml\nA:\n  X: 3\n").unwrap();
        let f = load_flat(&dir.path().join("sub/child.yaml")).unwrap();
        assert_eq!(f.get("A.X").map(|v| &v.0), Some(&Node::Int(3)));
        assert_eq!(f.get("A.Y").map(|v| &v.0), Some(&Node::Int(2)));
        assert!(f.get("Z").is_some_and(|(_, file)| file.ends_with("base.yaml")));
        std::fs::write(dir.path().join("loop.yaml"), "_BASE_: loop.yaml\n").unwrap();
        let e = load_flat(&dir.path().join("loop.yaml")).unwrap_err();
        assert!(format!("{e:#}").contains("cycle"), "{e:#}");
    }
}
