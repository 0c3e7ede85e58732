//! detectron2 `subsample_labels`: a fixed-size, fixed-fraction random sample of positives and
//! negatives (TRAINING.md §5.3, §6.1).

use super::rng::TrainRng;
use rand::seq::SliceRandom;

/// How the kept positives / negatives are ordered and chosen.
pub enum Shuffle<'a> {
    /// Random subset in random order (`torch.randperm(n)[:k]`), from the trainer's stream.
    Random(&'a mut TrainRng),
    /// The first `k` in ascending index order: the identity permutation the golden training
    /// step uses to make the ROI order deterministic.
    Identity,
}

impl Shuffle<'_> {
    fn choose(&mut self, mut idx: Vec<usize>, k: usize) -> Vec<usize> {
        match self {
            Shuffle::Identity => {
                idx.truncate(k);
                idx
            }
            Shuffle::Random(rng) => {
                let (chosen, _) = idx.partial_shuffle(&mut **rng, k);
                chosen.to_vec()
            }
        }
    }
}

/// Positive and negative sample indices into `labels`.
///
/// `labels`: −1 ignore, `bg_label` negative, anything else positive. num_pos =
/// min(#positives, ⌊num_samples·positive_fraction⌋), num_neg = min(#negatives, num_samples − num_pos).
pub fn subsample_labels(
    labels: &[i64],
    num_samples: usize,
    positive_fraction: f32,
    bg_label: i64,
    shuffle: &mut Shuffle,
) -> (Vec<usize>, Vec<usize>) {
    let positive: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] != -1 && labels[i] != bg_label).collect();
    let negative: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == bg_label).collect();
    let pos_quota = (num_samples as f64 * positive_fraction as f64) as usize;
    let num_pos = positive.len().min(pos_quota);
    let num_neg = negative.len().min(num_samples - num_pos);
    let pos = shuffle.choose(positive, num_pos);
    let neg = shuffle.choose(negative, num_neg);
    (pos, neg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::rng::seeded;

    #[test]
    fn quotas_and_identity_order() {
        let labels = [1, 0, -1, 1, 0, 0, 1, 0];
        let (p, n) = subsample_labels(&labels, 4, 0.5, 0, &mut Shuffle::Identity);
        assert_eq!(p, vec![0, 3]);
        assert_eq!(n, vec![1, 4]);
        // fewer positives than the quota: negatives fill the rest
        let (p, n) = subsample_labels(&[1, 0, 0, 0, 0], 4, 0.5, 0, &mut Shuffle::Identity);
        assert_eq!((p.len(), n.len()), (1, 3));
    }

    #[test]
    fn random_sampling_is_a_seeded_subset() {
        let labels: Vec<i64> = (0..1000).map(|i| if i % 10 == 0 { 1 } else { 0 }).collect();
        let mut r1 = seeded(1, 0);
        let mut r2 = seeded(1, 0);
        let a = subsample_labels(&labels, 256, 0.5, 0, &mut Shuffle::Random(&mut r1));
        let b = subsample_labels(&labels, 256, 0.5, 0, &mut Shuffle::Random(&mut r2));
        assert_eq!(a, b);
        assert_eq!(a.0.len(), 100);
        assert_eq!(a.1.len(), 156);
        assert!(a.0.iter().all(|&i| labels[i] == 1));
        assert!(a.1.iter().all(|&i| labels[i] == 0));
        let mut sorted = a.1.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 156);
    }
}
