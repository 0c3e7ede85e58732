//! pycocotools `COCOeval` (Python version): `evaluate()`, `accumulate()`, `summarize()` with the
//! default parameters, reproduced step by step — stable merge sorts on −score, greedy matching
//! with ignored GTs last, the `np.spacing(1)` precision guard, `searchsorted(side='left')`
//! sampling at the 101 recall thresholds and NumPy's pairwise summation in the final means.

use crate::data::coco::{CocoApi, CocoGt, Detection, GtAnn};
use crate::structures::rle::{bbox_iou, mask_iou};
use std::collections::{BTreeSet, HashMap};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IouType {
    Segm,
    Bbox,
}

/// The 12 numbers of `COCOeval.stats`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CocoStats(pub [f64; 12]);

impl CocoStats {
    pub const NAMES: [&'static str; 12] = ["AP", "AP50", "AP75", "APs", "APm", "APl", "AR1", "AR10", "AR100", "ARs", "ARm", "ARl"];

    pub fn ap(&self) -> f64 {
        self.0[0]
    }
    pub fn ap50(&self) -> f64 {
        self.0[1]
    }
    pub fn ap75(&self) -> f64 {
        self.0[2]
    }
    pub fn ar100(&self) -> f64 {
        self.0[8]
    }

    /// `summarize()`'s printed lines.
    pub fn summary_lines(&self) -> Vec<String> {
        let rows: [(bool, &str, &str, usize); 12] = [
            (true, "0.50:0.95", "all", 100),
            (true, "0.50", "all", 100),
            (true, "0.75", "all", 100),
            (true, "0.50:0.95", "small", 100),
            (true, "0.50:0.95", "medium", 100),
            (true, "0.50:0.95", "large", 100),
            (false, "0.50:0.95", "all", 1),
            (false, "0.50:0.95", "all", 10),
            (false, "0.50:0.95", "all", 100),
            (false, "0.50:0.95", "small", 100),
            (false, "0.50:0.95", "medium", 100),
            (false, "0.50:0.95", "large", 100),
        ];
        rows.iter()
            .zip(self.0)
            .map(|(&(ap, iou, area, md), v)| {
                let (title, ty) = if ap { ("Average Precision", "(AP)") } else { ("Average Recall", "(AR)") };
                format!(" {title:<18} {ty} @[ IoU={iou:<9} | area={area:>6} | maxDets={md:>3} ] = {v:0.3}")
            })
            .collect()
    }
}

/// `np.linspace(start, stop, num)`: `i * step + start`, the last value exactly `stop`.
fn linspace(start: f64, stop: f64, num: usize) -> Vec<f64> {
    let step = (stop - start) / (num - 1) as f64;
    let mut v: Vec<f64> = (0..num).map(|i| i as f64 * step + start).collect();
    v[num - 1] = stop;
    v
}

/// NumPy's pairwise summation of a contiguous float64 array (`np.add.reduce`).
fn pairwise_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += x;
        }
        res
    } else if n <= 128 {
        let mut r = [0.0f64; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - (n % 8) {
            for j in 0..8 {
                r[j] += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum(&a[..n2]) + pairwise_sum(&a[n2..])
    }
}

struct Params {
    iou_thrs: Vec<f64>,
    rec_thrs: Vec<f64>,
    max_dets: [usize; 3],
    area_rng: [[f64; 2]; 4],
}

impl Params {
    fn default_segm() -> Params {
        Params {
            iou_thrs: linspace(0.5, 0.95, 10),
            rec_thrs: linspace(0.0, 1.0, 101),
            max_dets: [1, 10, 100],
            area_rng: [[0.0, 1e10], [0.0, 32.0 * 32.0], [32.0 * 32.0, 96.0 * 96.0], [96.0 * 96.0, 1e10]],
        }
    }
}

/// `evaluateImg` output for one (category, area range, image).
struct EvalImg {
    dt_scores: Vec<f64>,
    /// [T][D]: matched GT id (0 = unmatched).
    dt_matches: Vec<Vec<i64>>,
    dt_ignore: Vec<Vec<bool>>,
    gt_ignore: Vec<bool>,
}

/// Runs COCOeval on `gt` and the loaded detections (class-aware over the GT categories, as
/// `useCats = 1`); returns `stats`.
pub fn evaluate(gt: &CocoGt, dts: &[Detection], iou_type: IouType, api: CocoApi) -> CocoStats {
    let p = Params::default_segm();
    let cat_ids: Vec<i64> = gt.category_ids.clone();
    let img_ids: Vec<i64> = match api {
        CocoApi::Stock => gt.images.iter().map(|i| i.id).collect::<BTreeSet<_>>().into_iter().collect(),
        // Modified UOAIS API: only images with at least one detection.
        CocoApi::Uoais => dts.iter().map(|d| d.image_id).collect::<BTreeSet<_>>().into_iter().collect(),
    };
    let img_set: BTreeSet<i64> = img_ids.iter().copied().collect();
    let cat_set: BTreeSet<i64> = cat_ids.iter().copied().collect();

    // _prepare: per (image, category), in file order.
    let mut gts: HashMap<(i64, i64), Vec<&GtAnn>> = HashMap::new();
    for img in &img_ids {
        for a in gt.annotations.iter().filter(|a| a.image_id == *img && cat_set.contains(&a.category_id)) {
            gts.entry((a.image_id, a.category_id)).or_default().push(a);
        }
    }
    let mut dtm: HashMap<(i64, i64), Vec<&Detection>> = HashMap::new();
    for d in dts.iter().filter(|d| img_set.contains(&d.image_id) && cat_set.contains(&d.category_id)) {
        dtm.entry((d.image_id, d.category_id)).or_default().push(d);
    }
    let max_det = p.max_dets[2];
    let empty_g: Vec<&GtAnn> = Vec::new();
    let empty_d: Vec<&Detection> = Vec::new();

    // computeIoU: detections sorted by score (stable), capped at maxDets[-1]; D × G.
    let mut ious: HashMap<(i64, i64), Vec<Vec<f64>>> = HashMap::new();
    for &img in &img_ids {
        for &cat in &cat_ids {
            let g = gts.get(&(img, cat)).unwrap_or(&empty_g);
            let d = dtm.get(&(img, cat)).unwrap_or(&empty_d);
            if g.is_empty() || d.is_empty() {
                continue;
            }
            let d = sorted_by_score(d, max_det);
            let m: Vec<Vec<f64>> = d
                .iter()
                .map(|dd| {
                    g.iter()
                        .map(|gg| match iou_type {
                            IouType::Bbox => bbox_iou(&dd.bbox, &gg.bbox, gg.iscrowd),
                            IouType::Segm => match (&dd.mask, &gg.mask) {
                                (Some(a), Some(b)) => mask_iou(a, b, gg.iscrowd),
                                _ => 0.0,
                            },
                        })
                        .collect()
                })
                .collect();
            ious.insert((img, cat), m);
        }
    }

    // evaluateImg for catId → areaRng → imgId.
    let t_n = p.iou_thrs.len();
    let mut eval_imgs: Vec<Option<EvalImg>> = Vec::new();
    for &cat in &cat_ids {
        for a_rng in &p.area_rng {
            for &img in &img_ids {
                let g = gts.get(&(img, cat)).unwrap_or(&empty_g);
                let d = dtm.get(&(img, cat)).unwrap_or(&empty_d);
                eval_imgs.push(evaluate_img(g, d, ious.get(&(img, cat)), a_rng, max_det, &p.iou_thrs));
            }
        }
    }

    // accumulate.
    let (r_n, a_n, m_n, i_n) = (p.rec_thrs.len(), p.area_rng.len(), p.max_dets.len(), img_ids.len());
    let k_n = cat_ids.len();
    let mut precision = vec![-1.0f64; t_n * r_n * k_n * a_n * m_n];
    let mut recall = vec![-1.0f64; t_n * k_n * a_n * m_n];
    let pidx = |t: usize, r: usize, k: usize, a: usize, m: usize| (((t * r_n + r) * k_n + k) * a_n + a) * m_n + m;
    let ridx = |t: usize, k: usize, a: usize, m: usize| ((t * k_n + k) * a_n + a) * m_n + m;
    for k in 0..k_n {
        for a in 0..a_n {
            for (m, &md) in p.max_dets.iter().enumerate() {
                let es: Vec<&EvalImg> = (0..i_n).filter_map(|i| eval_imgs[k * a_n * i_n + a * i_n + i].as_ref()).collect();
                if es.is_empty() {
                    continue;
                }
                let mut scores = Vec::new();
                let mut cols: Vec<(usize, usize)> = Vec::new(); // (eval image, detection)
                for (e_i, e) in es.iter().enumerate() {
                    for d in 0..e.dt_scores.len().min(md) {
                        scores.push(e.dt_scores[d]);
                        cols.push((e_i, d));
                    }
                }
                let mut order: Vec<usize> = (0..scores.len()).collect();
                order.sort_by(|&x, &y| (-scores[x]).partial_cmp(&-scores[y]).unwrap_or(std::cmp::Ordering::Equal));
                let npig = es.iter().map(|e| e.gt_ignore.iter().filter(|&&g| !g).count()).sum::<usize>();
                if npig == 0 {
                    continue;
                }
                for t in 0..t_n {
                    let (mut tp, mut fp) = (0.0f64, 0.0f64);
                    let nd = order.len();
                    let mut rc = Vec::with_capacity(nd);
                    let mut pr = Vec::with_capacity(nd);
                    for &o in &order {
                        let (e_i, d) = cols[o];
                        let (matched, ignored) = (es[e_i].dt_matches[t][d] != 0, es[e_i].dt_ignore[t][d]);
                        if !ignored {
                            if matched {
                                tp += 1.0;
                            } else {
                                fp += 1.0;
                            }
                        }
                        rc.push(tp / npig as f64);
                        pr.push(tp / (fp + tp + f64::EPSILON));
                    }
                    recall[ridx(t, k, a, m)] = if nd > 0 { rc[nd - 1] } else { 0.0 };
                    for i in (1..nd).rev() {
                        if pr[i] > pr[i - 1] {
                            pr[i - 1] = pr[i];
                        }
                    }
                    for (ri, &thr) in p.rec_thrs.iter().enumerate() {
                        let pi = rc.partition_point(|&v| v < thr);
                        // The official try/except stops at the first threshold beyond the curve.
                        if pi >= nd {
                            for rj in ri..r_n {
                                precision[pidx(t, rj, k, a, m)] = 0.0;
                            }
                            break;
                        }
                        precision[pidx(t, ri, k, a, m)] = pr[pi];
                    }
                }
            }
        }
    }

    // summarize.
    let thr_index = |v: f64| p.iou_thrs.iter().position(|&t| t == v);
    let summarize = |ap: bool, iou: Option<f64>, area: usize, md: usize| -> f64 {
        let m = p.max_dets.iter().position(|&x| x == md).unwrap_or(2);
        let ts: Vec<usize> = match iou {
            Some(v) => thr_index(v).into_iter().collect(),
            None => (0..t_n).collect(),
        };
        let mut vals = Vec::new();
        for &t in &ts {
            if ap {
                for r in 0..r_n {
                    for k in 0..k_n {
                        vals.push(precision[pidx(t, r, k, area, m)]);
                    }
                }
            } else {
                for k in 0..k_n {
                    vals.push(recall[ridx(t, k, area, m)]);
                }
            }
        }
        let valid: Vec<f64> = vals.into_iter().filter(|&v| v > -1.0).collect();
        if valid.is_empty() {
            -1.0
        } else {
            pairwise_sum(&valid) / valid.len() as f64
        }
    };
    CocoStats([
        summarize(true, None, 0, 100),
        summarize(true, Some(0.5), 0, 100),
        summarize(true, Some(0.75), 0, 100),
        summarize(true, None, 1, 100),
        summarize(true, None, 2, 100),
        summarize(true, None, 3, 100),
        summarize(false, None, 0, 1),
        summarize(false, None, 0, 10),
        summarize(false, None, 0, 100),
        summarize(false, None, 1, 100),
        summarize(false, None, 2, 100),
        summarize(false, None, 3, 100),
    ])
}

/// Stable sort on −score (NumPy `argsort(kind='mergesort')`), first `cap` kept.
fn sorted_by_score<'a>(d: &[&'a Detection], cap: usize) -> Vec<&'a Detection> {
    let mut v = d.to_vec();
    v.sort_by(|a, b| (-a.score).partial_cmp(&-b.score).unwrap_or(std::cmp::Ordering::Equal));
    v.truncate(cap);
    v
}

fn evaluate_img(g: &[&GtAnn], d: &[&Detection], ious: Option<&Vec<Vec<f64>>>, a_rng: &[f64; 2], max_det: usize, thrs: &[f64]) -> Option<EvalImg> {
    if g.is_empty() && d.is_empty() {
        return None;
    }
    let outside = |area: f64| area < a_rng[0] || area > a_rng[1];
    let g_ignore_raw: Vec<bool> = g.iter().map(|x| x.iscrowd || outside(x.area)).collect();
    // Non-ignored GTs first (stable).
    let mut gtind: Vec<usize> = (0..g.len()).collect();
    gtind.sort_by_key(|&i| g_ignore_raw[i]);
    let gs: Vec<&GtAnn> = gtind.iter().map(|&i| g[i]).collect();
    let gt_ig: Vec<bool> = gtind.iter().map(|&i| g_ignore_raw[i]).collect();
    let ds = sorted_by_score(d, max_det);
    let (t_n, g_n, d_n) = (thrs.len(), gs.len(), ds.len());
    let mut gtm = vec![vec![0i64; g_n]; t_n];
    let mut dtm = vec![vec![0i64; d_n]; t_n];
    let mut dt_ig = vec![vec![false; d_n]; t_n];
    if let Some(ious) = ious.filter(|m| !m.is_empty()) {
        for (ti, &t) in thrs.iter().enumerate() {
            for (di, dd) in ds.iter().enumerate() {
                let mut iou = t.min(1.0 - 1e-10);
                let mut m: isize = -1;
                for gi in 0..g_n {
                    if gtm[ti][gi] > 0 && !gs[gi].iscrowd {
                        continue;
                    }
                    if m > -1 && !gt_ig[m as usize] && gt_ig[gi] {
                        break;
                    }
                    let v = ious[di][gtind[gi]];
                    if v < iou {
                        continue;
                    }
                    iou = v;
                    m = gi as isize;
                }
                if m == -1 {
                    continue;
                }
                let m = m as usize;
                dt_ig[ti][di] = gt_ig[m];
                dtm[ti][di] = gs[m].id;
                gtm[ti][m] = dd.id;
            }
        }
    }
    for ti in 0..t_n {
        for di in 0..d_n {
            if dtm[ti][di] == 0 && outside(ds[di].area) {
                dt_ig[ti][di] = true;
            }
        }
    }
    Some(EvalImg { dt_scores: ds.iter().map(|x| x.score).collect(), dt_matches: dtm, dt_ignore: dt_ig, gt_ignore: gt_ig })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numpy_linspace_and_sum() {
        let t = linspace(0.5, 0.95, 10);
        assert_eq!(t[8], 0.8999999999999999);
        assert_eq!(t[5], 0.75);
        let v: Vec<f64> = (0..300).map(|i| 0.1 * i as f64).collect();
        assert!((pairwise_sum(&v) - v.iter().sum::<f64>()).abs() < 1e-9);
    }
}
