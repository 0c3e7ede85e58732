//! The config keys a YAML file may set ([`known_keys.txt`](known_keys.txt): the leaves of the
//! official code's complete config, detectron2 + AdelaiDet + UOAIS defaults) and, for a key
//! outside them, the nearest valid one.

use std::collections::BTreeSet;
use std::sync::OnceLock;

const LIST: &str = include_str!("known_keys.txt");

/// Every valid dotted key (leaves only; `_BASE_` is handled by the loader).
pub fn known_keys() -> &'static BTreeSet<&'static str> {
    static KEYS: OnceLock<BTreeSet<&'static str>> = OnceLock::new();
    KEYS.get_or_init(|| LIST.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).collect())
}

pub fn is_known(key: &str) -> bool {
    known_keys().contains(key)
}

/// Whether `prefix` names a group of keys (`MODEL.ROI_HEADS`).
pub fn is_section(prefix: &str) -> bool {
    let p = format!("{prefix}.");
    known_keys().range(p.as_str()..).next().is_some_and(|k| k.starts_with(&p))
}

/// Why `key` is not valid, and the nearest valid key, as one sentence.
pub fn explain_unknown(key: &str) -> String {
    if is_section(key) {
        return format!("{key} is a group of keys, not a value");
    }
    // A leaf given a mapping: `MODEL.WEIGHTS: {X: 1}` flattens to `MODEL.WEIGHTS.X`.
    let parts: Vec<&str> = key.split('.').collect();
    for i in 1..parts.len() {
        let prefix = parts[..i].join(".");
        if is_known(&prefix) {
            return format!("unknown key {key}: {prefix} takes a value, not a mapping");
        }
    }
    let near = nearest(key);
    if levenshtein(&key.to_ascii_uppercase(), near) <= (key.len() / 4).max(2) {
        return format!("unknown key {key} (nearest valid key: {near})");
    }
    // Nothing close: say which level holds no such name, and what that level holds.
    let i = (1..=parts.len()).find(|&i| !is_section(&parts[..i].join("."))).unwrap_or(parts.len()) - 1;
    let parent = parts[..i].join(".");
    let names = children(&parent);
    let level = if parent.is_empty() { "the top level".to_string() } else { parent.clone() };
    let listing = if names.len() <= 30 { format!("; {level} holds {}", names.join(", ")) } else { String::new() };
    format!("unknown key {key}: {level} has no {} (nearest valid key: {near}{listing})", parts[i])
}

/// The names one level below `parent` ("" for the top level).
fn children(parent: &str) -> Vec<&'static str> {
    let p = if parent.is_empty() { String::new() } else { format!("{parent}.") };
    let mut names: Vec<&'static str> =
        known_keys().iter().filter_map(|k| k.strip_prefix(p.as_str())).map(|rest| rest.split('.').next().unwrap_or(rest)).collect();
    names.dedup();
    names
}

/// The valid key closest to `key` (edit distance, ignoring case).
pub fn nearest(key: &str) -> &'static str {
    let k = key.to_ascii_uppercase();
    known_keys().iter().copied().min_by_key(|c| (levenshtein(&k, c), c.len())).unwrap_or("")
}

/// Levenshtein distance over bytes (keys are ASCII).
pub fn levenshtein(a: &str, b: &str) -> usize {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for i in 1..=a.len() {
        cur[0] = i;
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn list_and_suggestions() {
        assert!(known_keys().len() > 350);
        assert!(is_known("MODEL.ROI_HEADS.SCORE_THRESH_TEST") && is_known("SEED") && !is_known("MODEL"));
        assert!(is_section("MODEL.ROI_HEADS") && is_section("MODEL") && !is_section("MODEL.WEIGHTS") && !is_section("MODEL.ROI"));
        assert_eq!(levenshtein("kitten", "sitting"), 3);
        assert_eq!(nearest("MODEL.ROI_HEADS.SCORE_THRESH_TST"), "MODEL.ROI_HEADS.SCORE_THRESH_TEST");
        assert_eq!(nearest("model.roi_heads.nms_thresh_test"), "MODEL.ROI_HEADS.NMS_THRESH_TEST");
        assert_eq!(nearest("MODLE.WEIGHTS"), "MODEL.WEIGHTS");
        assert!(explain_unknown("MODEL.ROI_HEADS").contains("group of keys"));
        assert!(explain_unknown("MODEL.WEIGHTS.X").contains("MODEL.WEIGHTS takes a value"));
        let e = explain_unknown("MY_SETTINGS.SPEED");
        assert!(e.contains("the top level has no MY_SETTINGS") && e.contains("holds CUDNN_BENCHMARK, DATALOADER"), "{e}");
        let e = explain_unknown("MODEL.ROI_HEADS.ZZZZZZZZZZ");
        assert!(e.contains("MODEL.ROI_HEADS has no ZZZZZZZZZZ") && e.contains("holds BATCH_SIZE_PER_IMAGE, IN_FEATURES"), "{e}");
    }
}
