//! The golden state-dict listings (`full_rgbd_state_dict.txt`): one `name<TAB>dtype<TAB>[shape]`
//! line per entry in state-dict order, then `TOTAL<TAB>params=N<TAB>buffer_elements=M`.
//! Parsing, and comparing a model's requested tensors against it.

use uoais::checkpoint::RequestedTensor;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ListingEntry {
    pub name: String,
    pub dtype: String,
    pub shape: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateDictListing {
    pub entries: Vec<ListingEntry>,
    /// Learnable parameter elements (the `TOTAL` line).
    pub params: usize,
    /// FrozenBN buffer elements (the `TOTAL` line).
    pub buffer_elements: usize,
}

/// FrozenBatchNorm2d buffers (weight, bias, running_mean, running_var of a ResNet's `norm`
/// modules) are buffers, not parameters, in detectron2: they count as buffer elements.
pub fn is_frozen_bn_buffer(name: &str) -> bool {
    let mut parts = name.rsplit('.');
    let last = parts.next().unwrap_or("");
    let module = parts.next().unwrap_or("");
    name.starts_with("backbone.bottom_up")
        && module == "norm"
        && matches!(last, "weight" | "bias" | "running_mean" | "running_var")
}

impl StateDictListing {
    pub fn read(path: &Path) -> Result<StateDictListing> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("bad state-dict listing {}", path.display()))
    }

    pub fn parse(text: &str) -> Result<StateDictListing> {
        let mut entries = Vec::new();
        let mut total = None;
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let lineno = i + 1;
            if total.is_some() {
                bail!("line {lineno}: entries after the TOTAL line");
            }
            let fields: Vec<&str> = line.split('\t').collect();
            if fields.first() == Some(&"TOTAL") {
                let value = |prefix: &str| -> Result<usize> {
                    let f = fields.iter().find_map(|f| f.strip_prefix(prefix));
                    let f = f.with_context(|| format!("line {lineno}: TOTAL line lacks {prefix}N"))?;
                    f.parse().with_context(|| format!("line {lineno}: {prefix}{f} is not a count"))
                };
                total = Some((value("params=")?, value("buffer_elements=")?));
                continue;
            }
            let [name, dtype, shape] = fields.as_slice() else {
                bail!("line {lineno}: expected name<TAB>dtype<TAB>[shape], got {line:?}");
            };
            let shape: Vec<usize> =
                serde_json::from_str(shape).with_context(|| format!("line {lineno}: shape {shape:?} is not a JSON list of sizes"))?;
            entries.push(ListingEntry { name: name.to_string(), dtype: dtype.to_string(), shape });
        }
        let (params, buffer_elements) = total.context("no TOTAL line at the end")?;
        Ok(StateDictListing { entries, params, buffer_elements })
    }

    /// (parameter elements, buffer elements) of the entries, split by [`is_frozen_bn_buffer`].
    pub fn counted(&self) -> (usize, usize) {
        split_counts(self.entries.iter().map(|e| (e.name.as_str(), e.shape.as_slice())))
    }
}

fn split_counts<'a>(items: impl Iterator<Item = (&'a str, &'a [usize])>) -> (usize, usize) {
    let (mut params, mut buffers) = (0, 0);
    for (name, shape) in items {
        let n: usize = shape.iter().product();
        if is_frozen_bn_buffer(name) {
            buffers += n;
        } else {
            params += n;
        }
    }
    (params, buffers)
}

/// How a model's tensors differ from a listing.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ListingDiff {
    /// In the listing, never requested by the model.
    pub missing: Vec<String>,
    /// Requested by the model, not in the listing.
    pub unexpected: Vec<String>,
    /// (name, listing shape, model shape).
    pub misshaped: Vec<(String, Vec<usize>, Vec<usize>)>,
    /// Same names, different order (informational: request order is construction order).
    pub order_differs: bool,
    pub expected_counts: (usize, usize),
    pub actual_counts: (usize, usize),
}

impl ListingDiff {
    /// Same names with the same shapes (order aside) and the same parameter/buffer totals.
    pub fn is_match(&self) -> bool {
        self.missing.is_empty() && self.unexpected.is_empty() && self.misshaped.is_empty() && self.expected_counts == self.actual_counts
    }
}

pub fn compare_listing(expected: &StateDictListing, actual: &[RequestedTensor]) -> ListingDiff {
    let want: BTreeMap<&str, &[usize]> = expected.entries.iter().map(|e| (e.name.as_str(), e.shape.as_slice())).collect();
    let have: BTreeMap<&str, &[usize]> = actual.iter().map(|t| (t.name.as_str(), t.shape.as_slice())).collect();
    let missing = want.keys().filter(|k| !have.contains_key(*k)).map(|k| k.to_string()).collect();
    let unexpected = have.keys().filter(|k| !want.contains_key(*k)).map(|k| k.to_string()).collect();
    let misshaped = want
        .iter()
        .filter_map(|(k, w)| have.get(k).filter(|h| *h != w).map(|h| (k.to_string(), w.to_vec(), h.to_vec())))
        .collect();
    let common_expected: Vec<&str> = expected.entries.iter().map(|e| e.name.as_str()).filter(|n| have.contains_key(n)).collect();
    let common_actual: Vec<&str> = actual.iter().map(|t| t.name.as_str()).filter(|n| want.contains_key(n)).collect();
    ListingDiff {
        missing,
        unexpected,
        misshaped,
        order_differs: common_expected != common_actual,
        expected_counts: (expected.params, expected.buffer_elements),
        actual_counts: split_counts(actual.iter().map(|t| (t.name.as_str(), t.shape.as_slice()))),
    }
}

impl fmt::Display for ListingDiff {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "state dict vs listing: {} missing, {} unexpected, {} with a wrong shape; params {} (listing {}), buffer elements {} (listing {}){}",
            self.missing.len(),
            self.unexpected.len(),
            self.misshaped.len(),
            self.actual_counts.0,
            self.expected_counts.0,
            self.actual_counts.1,
            self.expected_counts.1,
            if self.order_differs { "; order differs" } else { "" }
        )?;
        let show = |f: &mut fmt::Formatter<'_>, title: &str, items: Vec<String>| -> fmt::Result {
            if !items.is_empty() {
                writeln!(f, "  {title} [{}]:", items.len())?;
                for i in items.iter().take(20) {
                    writeln!(f, "    {i}")?;
                }
                if items.len() > 20 {
                    writeln!(f, "    ... and {} more", items.len() - 20)?;
                }
            }
            Ok(())
        };
        show(f, "missing (in the listing, not built)", self.missing.clone())?;
        show(f, "unexpected (built, not in the listing)", self.unexpected.clone())?;
        show(f, "wrong shape (listing vs model)", self.misshaped.iter().map(|(n, w, h)| format!("{n}: {w:?} vs {h:?}")).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "a.weight\tfloat32\t[2, 3]\nbackbone.bottom_up.stem.conv1.norm.running_var\tfloat32\t[3]\nb\tfloat32\t[]\nTOTAL\tparams=7\tbuffer_elements=3\n";

    fn req(name: &str, shape: &[usize]) -> RequestedTensor {
        RequestedTensor { name: name.into(), shape: shape.to_vec() }
    }

    #[test]
    fn parses_and_counts() {
        let l = StateDictListing::parse(TEXT).unwrap();
        assert_eq!(l.entries.len(), 3);
        assert_eq!(l.entries[2].shape, Vec::<usize>::new());
        assert_eq!((l.params, l.buffer_elements), (7, 3));
        assert_eq!(l.counted(), (7, 3));
    }

    #[test]
    fn rejects_malformed_listings() {
        assert!(StateDictListing::parse("a\tfloat32\t[2]\n").unwrap_err().to_string().contains("TOTAL"));
        let e = StateDictListing::parse("a\tfloat32\t[2,x]\nTOTAL\tparams=1\tbuffer_elements=0\n").unwrap_err();
        assert!(format!("{e:#}").contains("line 1"), "{e:#}");
    }

    #[test]
    fn diff_names_shapes_and_order() {
        let l = StateDictListing::parse(TEXT).unwrap();
        let same = vec![req("a.weight", &[2, 3]), req("backbone.bottom_up.stem.conv1.norm.running_var", &[3]), req("b", &[])];
        assert!(compare_listing(&l, &same).is_match());
        let reordered = vec![same[2].clone(), same[0].clone(), same[1].clone()];
        let d = compare_listing(&l, &reordered);
        assert!(d.is_match() && d.order_differs);
        let wrong = vec![req("a.weight", &[3, 2]), req("c", &[1])];
        let d = compare_listing(&l, &wrong);
        assert!(!d.is_match());
        assert_eq!(d.missing, vec!["b".to_string(), "backbone.bottom_up.stem.conv1.norm.running_var".to_string()]);
        assert_eq!(d.unexpected, vec!["c".to_string()]);
        assert_eq!(d.misshaped, vec![("a.weight".to_string(), vec![2, 3], vec![3, 2])]);
        let text = d.to_string();
        assert!(text.contains("2 missing, 1 unexpected, 1 with a wrong shape") && text.contains("a.weight: [2, 3] vs [3, 2]"), "{text}");
    }

    #[test]
    fn buffer_rule() {
        assert!(is_frozen_bn_buffer("backbone.bottom_up_rgb.res2.0.conv1.norm.weight"));
        assert!(is_frozen_bn_buffer("backbone.bottom_up_depth.stem.conv_1.norm.running_mean"));
        assert!(!is_frozen_bn_buffer("backbone.bottom_up_rgb.res2.0.conv1.weight"));
        assert!(!is_frozen_bn_buffer("roi_heads.box_head.norm.weight"));
    }
}
