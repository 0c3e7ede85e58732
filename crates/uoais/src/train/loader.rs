//! Background data loading: worker threads read and map samples ahead of the training loop,
//! delivered in stream order. Sample k is read and augmented with the RNG stream (seed, k), so
//! the result does not depend on the number of workers or on timing.

use super::mapper::{Mapper, SourceSample, TrainSample};
use super::rng::seeded;
use super::sampler::TrainingSampler;
use anyhow::{anyhow, Context, Result};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;

/// A dataset the loader can read from several threads.
pub trait SampleSource: Send + Sync {
    fn len(&self) -> usize;
    fn load(&self, index: usize) -> Result<SourceSample>;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Salt separating the augmentation streams from every other consumer of the seed.
const AUGMENT_SALT: u64 = 0xA5A5_0000_0000_0000;

pub struct Loader {
    rx: Receiver<(u64, Result<TrainSample>)>,
    pending: BTreeMap<u64, Result<TrainSample>>,
    next: u64,
    stop: Arc<AtomicBool>,
    workers: Vec<JoinHandle<()>>,
}

impl Loader {
    /// Starts `workers` threads producing samples `start, start + 1, …` of the sampler's stream.
    pub fn spawn(
        source: Arc<dyn SampleSource>,
        mapper: Mapper,
        seed: u64,
        shuffle: bool,
        start: u64,
        workers: usize,
    ) -> Result<Loader> {
        if source.is_empty() {
            anyhow::bail!("the training set is empty");
        }
        let workers = workers.max(1);
        let (tx, rx) = sync_channel(2 * workers);
        let stop = Arc::new(AtomicBool::new(false));
        let mut handles = Vec::with_capacity(workers);
        for w in 0..workers {
            let (tx, source, mapper, stop) = (tx.clone(), source.clone(), mapper.clone(), stop.clone());
            let h = std::thread::Builder::new()
                .name(format!("uoais-loader-{w}"))
                .spawn(move || {
                    let mut sampler = TrainingSampler::new(source.len(), seed, shuffle);
                    let mut k = start + w as u64;
                    while !stop.load(Ordering::Relaxed) {
                        let index = sampler.index(k);
                        let r = source
                            .load(index)
                            .and_then(|s| mapper.map(&s, &mut seeded(seed ^ AUGMENT_SALT, k)))
                            .with_context(|| format!("training sample {index}"));
                        if tx.send((k, r)).is_err() {
                            break;
                        }
                        k += workers as u64;
                    }
                })
                .context("cannot start a data-loader thread")?;
            handles.push(h);
        }
        Ok(Loader { rx, pending: BTreeMap::new(), next: start, stop, workers: handles })
    }

    /// Number of samples handed out so far in the stream (including the start offset).
    pub fn position(&self) -> u64 {
        self.next
    }

    /// The next sample in stream order.
    pub fn next_sample(&mut self) -> Result<TrainSample> {
        loop {
            if let Some(r) = self.pending.remove(&self.next) {
                self.next += 1;
                return r;
            }
            let (k, r) = self.rx.recv().map_err(|_| anyhow!("the data-loader threads stopped"))?;
            self.pending.insert(k, r);
        }
    }

    pub fn next_batch(&mut self, n: usize) -> Result<Vec<TrainSample>> {
        (0..n).map(|_| self.next_sample()).collect()
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Unblock workers waiting on a full channel, then wait for them.
        while self.rx.try_recv().is_ok() {}
        for h in self.workers.drain(..) {
            while !h.is_finished() {
                while self.rx.try_recv().is_ok() {}
                std::thread::yield_now();
            }
            let _ = h.join();
        }
    }
}
