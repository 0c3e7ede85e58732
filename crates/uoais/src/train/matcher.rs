//! detectron2 `Matcher`: assigns each prediction (anchor / proposal) its best ground-truth
//! element and a label from IoU thresholds, optionally with the "low-quality" matches of
//! Faster R-CNN (TRAINING.md §5.2, §6.1).

use anyhow::{bail, Result};

#[derive(Debug, Clone, PartialEq)]
pub struct Matcher {
    /// The configured thresholds with −∞ prepended and +∞ appended.
    thresholds: Vec<f32>,
    labels: Vec<i8>,
    allow_low_quality_matches: bool,
}

/// The matcher's verdict per prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct Matches {
    /// Best ground-truth index (first on ties; 0 when there is no ground truth).
    pub matched_idx: Vec<usize>,
    /// One of the configured labels (1 = foreground, 0 = background, −1 = ignore for the UOAIS configs).
    pub labels: Vec<i8>,
    /// The best IoU (0 when there is no ground truth).
    pub max_quality: Vec<f32>,
}

impl Matcher {
    /// `thresholds` ascending; `labels.len() == thresholds.len() + 1`, each in {−1, 0, 1}.
    pub fn new(thresholds: &[f32], labels: &[i32], allow_low_quality_matches: bool) -> Result<Self> {
        if thresholds.windows(2).any(|w| w[0] > w[1]) {
            bail!("matcher: IoU thresholds {thresholds:?} are not ascending");
        }
        if labels.len() != thresholds.len() + 1 {
            bail!("matcher: {} labels for {} thresholds (need one more label)", labels.len(), thresholds.len());
        }
        if labels.iter().any(|l| !(-1..=1).contains(l)) {
            bail!("matcher: labels {labels:?} must be -1, 0 or 1");
        }
        let mut t = Vec::with_capacity(thresholds.len() + 2);
        t.push(f32::NEG_INFINITY);
        t.extend_from_slice(thresholds);
        t.push(f32::INFINITY);
        Ok(Matcher { thresholds: t, labels: labels.iter().map(|&l| l as i8).collect(), allow_low_quality_matches })
    }

    /// Matches `num_preds` predictions against the rows of `quality` (one row per ground-truth
    /// element, `num_preds` columns: the `pairwise_iou(gt, preds)` matrix).
    pub fn match_quality(&self, quality: &[Vec<f32>], num_preds: usize) -> Matches {
        if quality.is_empty() || num_preds == 0 {
            return Matches {
                matched_idx: vec![0; num_preds],
                labels: vec![self.labels[0]; num_preds],
                max_quality: vec![0.0; num_preds],
            };
        }
        debug_assert!(quality.iter().all(|r| r.len() == num_preds));
        // torch.max(dim=0): first maximum wins; a NaN is the maximum once seen.
        let mut best = quality[0].clone();
        let mut idx = vec![0usize; num_preds];
        for (g, row) in quality.iter().enumerate().skip(1) {
            for (j, &q) in row.iter().enumerate() {
                if !best[j].is_nan() && (q > best[j] || q.is_nan()) {
                    best[j] = q;
                    idx[j] = g;
                }
            }
        }
        let mut labels = vec![1i8; num_preds];
        for (j, &v) in best.iter().enumerate() {
            for (k, &l) in self.labels.iter().enumerate() {
                if v >= self.thresholds[k] && v < self.thresholds[k + 1] {
                    labels[j] = l;
                }
            }
        }
        if self.allow_low_quality_matches {
            // Every prediction whose IoU with some GT equals that GT's best IoU is foreground
            // (ties included; a GT whose best IoU is 0 makes every IoU-0 prediction foreground,
            // as detectron2 does). The matched index stays the argmax GT.
            for row in quality {
                let m = row.iter().copied().fold(f32::NEG_INFINITY, |a, b| if b > a || b.is_nan() { b } else { a });
                for (j, &q) in row.iter().enumerate() {
                    if q == m {
                        labels[j] = 1;
                    }
                }
            }
        }
        Matches { matched_idx: idx, labels, max_quality: best }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_and_low_quality_matches() {
        let m = Matcher::new(&[0.3, 0.7], &[0, -1, 1], true).unwrap();
        // GT0 best IoU is 0.4 (pred 1, tie with pred 3); GT1 best is 0.9 (pred 2).
        let q = vec![vec![0.1, 0.4, 0.2, 0.4, 0.0], vec![0.05, 0.3, 0.9, 0.1, 0.0]];
        let r = m.match_quality(&q, 5);
        assert_eq!(r.matched_idx, vec![0, 0, 1, 0, 0]);
        assert_eq!(r.labels, vec![0, 1, 1, 1, 0]);
        let strict = Matcher::new(&[0.3, 0.7], &[0, -1, 1], false).unwrap();
        assert_eq!(strict.match_quality(&q, 5).labels, vec![0, -1, 1, -1, 0]);
    }

    #[test]
    fn no_ground_truth_gives_the_first_label() {
        let m = Matcher::new(&[0.5], &[0, 1], false).unwrap();
        let r = m.match_quality(&[], 3);
        assert_eq!(r.labels, vec![0, 0, 0]);
        assert_eq!(r.matched_idx, vec![0, 0, 0]);
    }

    #[test]
    fn rejects_bad_configs() {
        assert!(Matcher::new(&[0.7, 0.3], &[0, -1, 1], true).is_err());
        assert!(Matcher::new(&[0.5], &[0, -1, 1], true).is_err());
    }
}
