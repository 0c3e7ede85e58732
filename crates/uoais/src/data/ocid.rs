//! OCID (Object Clutter Indoor Dataset): ARID20, YCB10 and ARID10 (DATA.md §3).
//!
//! The walk visits exactly the official sub-folders in the official order; sequence folders
//! are sorted (the official code sorts them only for ARID20 and uses `os.listdir` order
//! elsewhere, which only changes the order of the floating-point sums). The floor/table flag is
//! the first folder below the subset, not the 5th path component the official code reads.

use crate::structures::bin_mask::LabelMap;
use crate::data::png::{check_size, read_label_png};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The subsets in evaluation order, with their category folders (none for ARID20).
pub const SUBSETS: [(&str, &[&str]); 3] = [
    ("ARID20", &[]),
    ("YCB10", &["cuboid", "curved", "mixed"]),
    ("ARID10", &["box", "curved", "fruits", "mixed", "non-fruits"]),
];

#[derive(Debug, Clone)]
pub struct OcidSample {
    /// `ARID20/floor/bottom/seq01/<frame>`: the key of its predictions file.
    pub key: String,
    pub rgb: PathBuf,
    pub depth: PathBuf,
    pub label: PathBuf,
    /// A `table` scene (labels 0, 1, 2 are background) rather than a `floor` scene (0, 1).
    pub table: bool,
}

/// Lists the OCID frames below `root`.
pub fn read_ocid(root: &Path) -> Result<Vec<OcidSample>> {
    let mut out = Vec::new();
    let mut found_subset = false;
    for (subset, categories) in SUBSETS {
        if !root.join(subset).is_dir() {
            continue;
        }
        found_subset = true;
        for place in ["floor", "table"] {
            for view in ["bottom", "top"] {
                let base = root.join(subset).join(place).join(view);
                let groups: Vec<PathBuf> = if categories.is_empty() { vec![base] } else { categories.iter().map(|c| base.join(c)).collect() };
                for g in groups {
                    if !g.is_dir() {
                        continue;
                    }
                    let mut seqs: Vec<PathBuf> = std::fs::read_dir(&g)
                        .with_context(|| format!("cannot list {}", g.display()))?
                        .filter_map(|e| e.ok().map(|e| e.path()))
                        .filter(|p| p.is_dir())
                        .collect();
                    seqs.sort();
                    for seq in seqs {
                        add_sequence(root, &seq, place == "table", &mut out)?;
                    }
                }
            }
        }
    }
    if !found_subset {
        bail!("{} is not an OCID folder: none of ARID20, YCB10, ARID10 exists", root.display());
    }
    if out.is_empty() {
        bail!("no OCID frames found below {}", root.display());
    }
    Ok(out)
}

fn add_sequence(root: &Path, seq: &Path, table: bool, out: &mut Vec<OcidSample>) -> Result<()> {
    let rgb_dir = seq.join("rgb");
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&rgb_dir)
        .with_context(|| format!("cannot list {}", rgb_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    frames.sort();
    for rgb in frames {
        let name = rgb.file_name().map(|n| n.to_os_string()).unwrap_or_default();
        let depth = seq.join("depth").join(&name);
        let label = seq.join("label").join(&name);
        for (p, what) in [(&depth, "depth image"), (&label, "label image")] {
            if !p.is_file() {
                bail!("missing {what} {} for {}", p.display(), rgb.display());
            }
        }
        let rel = seq.strip_prefix(root).unwrap_or(seq);
        let stem = rgb.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        let key = format!("{}/{stem}", rel.to_string_lossy().replace('\\', "/"));
        out.push(OcidSample { key, rgb, depth, label, table });
    }
    Ok(())
}

impl OcidSample {
    /// The GT label image with the floor / table labels set to 0; it must have the colour
    /// image's size.
    pub fn load_gt(&self) -> Result<LabelMap> {
        let (w, h) = image::image_dimensions(&self.rgb).with_context(|| format!("cannot read {}", self.rgb.display()))?;
        let labels = read_label_png(&self.label)?;
        check_size(&self.label, labels.height, labels.width, h as usize, w as usize)?;
        Ok(remove_labels(&labels, ocid_background_labels(self.table)))
    }
}

/// OCID background labels: 0 and 1 (floor) for `floor` scenes, 0, 1 and 2 for `table` scenes.
pub fn ocid_background_labels(scene_is_table: bool) -> &'static [u32] {
    if scene_is_table {
        &[0, 1, 2]
    } else {
        &[0, 1]
    }
}

/// The OCID GT: the label image with its background labels set to 0.
pub fn remove_labels(gt: &LabelMap, background: &[u32]) -> LabelMap {
    let labels = gt.labels.iter().map(|&l| if background.contains(&l) { 0 } else { l }).collect();
    LabelMap { height: gt.height, width: gt.width, labels }
}
