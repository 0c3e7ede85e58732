//! OSD (OSD-0.20-depth) with the OSD-Amodal annotations (DATA.md §2).
//!
//! ```text
//! <root>/image_color/<name>.png            colour, 640×480
//! <root>/disparity/<name>.png              depth in mm (16-bit)
//! <root>/annotation/<name>.png             visible label image (0 = background)
//! <root>/amodal_annotation/<name>_<id>.png     one amodal mask per object     (OSD-Amodal)
//! <root>/occlusion_annotation/<name>_<id>.png  invisible region, occluded objects only
//! ```
//!
//! Differences from the official loader, none of which changes a number on OSD: images are
//! paired by name rather than by position in three sorted lists (a missing file is an error
//! naming it), and an annotation file belongs to image `<name>` when its stem is exactly
//! `<name>_<integer>` rather than when its path contains the substring `<name>_`.

use super::ground_truth::ImageGt;
use crate::data::png::{check_size, read_label_png, read_mask_sized};
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct OsdSample {
    /// Image name (`learn6`); also the key of its predictions file.
    pub name: String,
    pub rgb: PathBuf,
    pub depth: PathBuf,
    pub annotation: PathBuf,
    /// `(id, path)` of its amodal masks, in sorted path order.
    pub amodal: Vec<(u32, PathBuf)>,
    /// `(id, path)` of its occlusion masks, in sorted path order.
    pub occlusion: Vec<(u32, PathBuf)>,
}

#[derive(Debug, Clone)]
pub struct OsdDataset {
    pub root: PathBuf,
    pub samples: Vec<OsdSample>,
    /// Whether `amodal_annotation/` exists (OSD-Amodal); without it only the visible
    /// evaluation runs.
    pub amodal: bool,
}

/// Sorted `*.png` paths of a folder.
pub(crate) fn pngs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let p = e.with_context(|| format!("cannot list {}", dir.display()))?.path();
        if p.is_file() && p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("png")) {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

fn stem(p: &Path) -> String {
    p.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string()
}

/// `<name>_<id>.png` files of a folder, grouped by image name.
fn per_object_files(dir: &Path) -> Result<BTreeMap<String, Vec<(u32, PathBuf)>>> {
    let mut map: BTreeMap<String, Vec<(u32, PathBuf)>> = BTreeMap::new();
    if !dir.is_dir() {
        return Ok(map);
    }
    for p in pngs(dir)? {
        let s = stem(&p);
        let parsed = s.rsplit_once('_').and_then(|(name, id)| id.parse::<u32>().ok().map(|id| (name.to_string(), id)));
        let Some((name, id)) = parsed else {
            bail!("{}: expected a file name <image>_<object id>.png", p.display());
        };
        map.entry(name).or_default().push((id, p));
    }
    Ok(map)
}

impl OsdDataset {
    pub fn open(root: &Path) -> Result<OsdDataset> {
        let colour = root.join("image_color");
        if !colour.is_dir() {
            bail!("{} is not an OSD folder: {} is missing", root.display(), colour.display());
        }
        let rgbs = pngs(&colour)?;
        if rgbs.is_empty() {
            bail!("no colour images in {}", colour.display());
        }
        let amodal_dir = root.join("amodal_annotation");
        let amodal = amodal_dir.is_dir();
        let mut amodal_files = per_object_files(&amodal_dir)?;
        let mut occ_files = per_object_files(&root.join("occlusion_annotation"))?;
        let annotations = pngs(&root.join("annotation")).unwrap_or_default();
        if annotations.len() > rgbs.len() {
            let names: std::collections::HashSet<String> = rgbs.iter().map(|p| stem(p)).collect();
            if let Some(extra) = annotations.iter().find(|p| !names.contains(&stem(p))) {
                bail!("{} has no colour image {}", extra.display(), colour.join(format!("{}.png", stem(extra))).display());
            }
        }
        let mut samples = Vec::with_capacity(rgbs.len());
        for rgb in rgbs {
            let name = stem(&rgb);
            let depth = root.join("disparity").join(format!("{name}.png"));
            let annotation = root.join("annotation").join(format!("{name}.png"));
            for (p, what) in [(&depth, "depth image"), (&annotation, "annotation")] {
                if !p.is_file() {
                    bail!("missing {what} {} for {}", p.display(), rgb.display());
                }
            }
            samples.push(OsdSample {
                amodal: amodal_files.remove(&name).unwrap_or_default(),
                occlusion: occ_files.remove(&name).unwrap_or_default(),
                name,
                rgb,
                depth,
                annotation,
            });
        }
        if let Some((name, files)) = amodal_files.into_iter().next() {
            bail!("{} belongs to no colour image ({name}.png is missing)", files[0].1.display());
        }
        Ok(OsdDataset { root: root.to_path_buf(), samples, amodal })
    }
}

impl OsdSample {
    /// Reads the image's annotations; all must have the colour image's size.
    pub fn load_gt(&self) -> Result<ImageGt> {
        let (w, h) = image::image_dimensions(&self.rgb).with_context(|| format!("cannot read {}", self.rgb.display()))?;
        let (h, w) = (h as usize, w as usize);
        let visible = read_label_png(&self.annotation)?;
        check_size(&self.annotation, visible.height, visible.width, h, w)?;
        let mut amodal = Vec::with_capacity(self.amodal.len());
        for (id, p) in &self.amodal {
            amodal.push((*id, read_mask_sized(p, h, w)?));
        }
        let mut occluded = Vec::with_capacity(self.occlusion.len());
        for (id, p) in &self.occlusion {
            occluded.push((*id, read_mask_sized(p, h, w)?));
        }
        let mut seen = std::collections::HashSet::new();
        for (id, p) in self.amodal.iter().chain(&self.occlusion) {
            if !seen.insert((p.parent().map(Path::to_path_buf), *id)) {
                bail!("{}: object id {id} appears twice for image {}", p.display(), self.name);
            }
        }
        Ok(ImageGt { height: h, width: w, visible, amodal, occluded })
    }
}
