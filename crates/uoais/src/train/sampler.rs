//! detectron2 `TrainingSampler`: an endless stream of random permutations of the dataset.
//! Sample k of the stream is a pure function of (seed, k), so a resumed run needs only the
//! number of samples already consumed.

use super::rng::seeded;
use rand::seq::SliceRandom;

/// Stream id of the sampler's permutations (other consumers use other ids).
const SAMPLER_STREAM: u64 = 1 << 40;

#[derive(Debug, Clone)]
pub struct TrainingSampler {
    len: usize,
    seed: u64,
    shuffle: bool,
    cached_epoch: Option<(u64, Vec<usize>)>,
}

impl TrainingSampler {
    pub fn new(len: usize, seed: u64, shuffle: bool) -> Self {
        TrainingSampler { len, seed, shuffle, cached_epoch: None }
    }

    fn permutation(&self, epoch: u64) -> Vec<usize> {
        let mut p: Vec<usize> = (0..self.len).collect();
        if self.shuffle {
            p.shuffle(&mut seeded(self.seed, SAMPLER_STREAM + epoch));
        }
        p
    }

    /// Dataset index of the stream's k-th sample.
    pub fn index(&mut self, k: u64) -> usize {
        let epoch = k / self.len as u64;
        let pos = (k % self.len as u64) as usize;
        if self.cached_epoch.as_ref().map(|(e, _)| *e) != Some(epoch) {
            self.cached_epoch = Some((epoch, self.permutation(epoch)));
        }
        self.cached_epoch.as_ref().map(|(_, p)| p[pos]).unwrap_or(pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_epoch_is_a_permutation() {
        let mut s = TrainingSampler::new(7, 3, true);
        for e in 0..3u64 {
            let mut v: Vec<usize> = (0..7).map(|i| s.index(e * 7 + i)).collect();
            v.sort_unstable();
            assert_eq!(v, (0..7).collect::<Vec<_>>());
        }
        let mut t = TrainingSampler::new(7, 3, true);
        assert_eq!(s.index(12), t.index(12));
    }
}
