//! Every specification reference in the code resolves: a `spec §N` (= `ARCHITECTURE.md §N`) or
//! `<FILE>.md §N.M` cited in a source comment names a heading of `docs/spec/<FILE>.md`, or a
//! numbered step `M.` inside section N of it.

use std::path::{Path, PathBuf};

const SPEC_FILES: &[&str] = &["ARCHITECTURE.md", "TRAINING.md", "DATA.md", "EVALUATION.md", "FEATURES.md"];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display())) {
        let p = e.unwrap().path();
        if p.is_dir() && !p.ends_with("fixtures") {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `(file, section numbers)` of every citation in `text`.
fn citations(text: &str) -> Vec<(String, Vec<u32>)> {
    let mut out = Vec::new();
    for (i, _) in text.match_indices(" §") {
        let before = &text[..i];
        let file = SPEC_FILES.iter().find(|f| before.ends_with(*f)).map(|f| f.to_string()).or_else(|| before.ends_with("spec").then(|| "ARCHITECTURE.md".to_string()));
        let Some(file) = file else { continue };
        let rest = &text[i + " §".len()..];
        let number: String = rest.chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
        let parts: Vec<u32> = number.split('.').filter(|p| !p.is_empty()).map(|p| p.parse().unwrap()).collect();
        if !parts.is_empty() {
            out.push((file, parts));
        }
    }
    out
}

/// The text of section `n` (from its `## n.` heading to the next `## ` heading).
fn section<'a>(doc: &'a str, n: u32) -> Option<&'a str> {
    let head = format!("\n## {n}. ");
    let start = doc.find(&head)? + 1;
    let end = doc[start + 3..].find("\n## ").map_or(doc.len(), |e| start + 3 + e);
    Some(&doc[start..end])
}

fn resolves(doc: &str, parts: &[u32]) -> bool {
    let Some(sec) = section(doc, parts[0]) else { return false };
    match parts {
        [_] => true,
        [n, m, ..] => {
            let sub = format!("\n### {n}.{m} ");
            sec.contains(&sub) || sec.lines().any(|l| l.starts_with(&format!("{m}. ")))
        }
        [] => false,
    }
}

#[test]
fn every_spec_reference_names_a_section_of_docs_spec() {
    let root = repo();
    let mut files = Vec::new();
    for dir in ["crates/uoais/src", "crates/uoais-dev/src", "src", "tests"] {
        rust_files(&root.join(dir), &mut files);
    }
    let mut checked = 0;
    let mut broken = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (file, parts) in citations(&text) {
            let doc = std::fs::read_to_string(root.join("docs/spec").join(&file)).unwrap_or_else(|e| panic!("docs/spec/{file}: {e}"));
            checked += 1;
            if !resolves(&doc, &parts) {
                let number = parts.iter().map(|p| p.to_string()).collect::<Vec<_>>().join(".");
                broken.push(format!("{}: {file} §{number}", f.strip_prefix(&root).unwrap().display()));
            }
        }
    }
    assert!(checked > 50, "only {checked} citations found: the scan is broken");
    assert!(broken.is_empty(), "citations without a section in docs/spec:\n{}", broken.join("\n"));
}

#[test]
fn citation_scan_reads_files_and_bare_spec() {
    let got = citations("see spec §8.4, TRAINING.md §6.3 and DATA.md §2; not 'other §1'");
    assert_eq!(got, vec![("ARCHITECTURE.md".into(), vec![8, 4]), ("TRAINING.md".into(), vec![6, 3]), ("DATA.md".into(), vec![2])]);
    let doc = "x\n## 2. Data\n1. read\n5. augment\n### 2.9 Sub\n## 3. Next\n";
    assert!(resolves(doc, &[2]) && resolves(doc, &[2, 5]) && resolves(doc, &[2, 9]));
    assert!(!resolves(doc, &[2, 6]) && !resolves(doc, &[4]));
}
