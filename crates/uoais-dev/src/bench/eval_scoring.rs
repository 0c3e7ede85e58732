//! Timing of the evaluation: scoring 640×480 metric cases in memory and end to end through
//! the saved-predictions path (`uoais bench --stage eval`).

use crate::metric_cases::cases::{list_cases, read_case, score_case, Case};
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;
use uoais::eval::dataset::{evaluate_dataset, saved_predictions, Dataset, EvalOptions};
use uoais::eval::Quirks;

/// `dir` itself if it holds cases, else its sub-folders that do.
fn case_groups(dir: &Path) -> Result<Vec<PathBuf>> {
    if !list_cases(dir)?.is_empty() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let p = e?.path();
        if p.is_dir() && !list_cases(&p)?.is_empty() {
            v.push(p);
        }
    }
    v.sort();
    Ok(v)
}

/// Times the scoring of `n` 640×480 images (the 640×480 cases of `dir`, repeated) and prints
/// both figures.
pub fn time_eval_scoring(dir: &Path, n: usize, quirks: Quirks) -> Result<()> {
    let mut cases = Vec::new();
    for g in case_groups(dir)? {
        for p in list_cases(&g)? {
            let c = read_case(&p)?;
            if (c.gt.height, c.gt.width) == (480, 640) && !c.gt.amodal.is_empty() {
                cases.push(c);
            }
        }
    }
    if cases.is_empty() {
        bail!("no 640x480 cases with amodal GT in {}", dir.display());
    }
    let images: Vec<&Case> = cases.iter().cycle().take(n).collect();
    let threads = rayon::current_num_threads();
    let t = Instant::now();
    let scored: Vec<_> = images.par_iter().map(|c| score_case(c, quirks)).collect();
    let mem = t.elapsed().as_secs_f64();
    println!("in memory: scored {} images (640x480; visible + OCID visible + amodal + occlusion) in {mem:.3} s on {threads} threads", scored.len());

    let tmp = tempfile::tempdir()?;
    let (root, preds) = (tmp.path().join("osd"), tmp.path().join("preds"));
    let repeat = n.div_ceil(cases.len());
    crate::metric_cases::osd_export::write_osd_layout(&cases, repeat, &root, &preds)?;
    // Keep exactly n images.
    let mut ds = uoais::data::osd::OsdDataset::open(&root)?;
    ds.samples.truncate(n);
    let opts = EvalOptions { quirks, score_thresh: Some(0.5), progress: false };
    let t = Instant::now();
    let mut p = saved_predictions(&preds);
    let report = evaluate_dataset(&Dataset::Osd(ds), &mut p, &opts)?;
    let full = t.elapsed().as_secs_f64();
    let count = match &report {
        uoais::eval::report::Report::Osd { images, .. } => images.len(),
        _ => 0,
    };
    println!("end to end: `eval --dataset osd --predictions` on {count} images in {full:.3} s on {threads} threads (reading PNG annotations and RLE predictions included)");
    Ok(())
}
