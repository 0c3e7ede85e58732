//! The bounded pool of model workers. At most `workers + queue` requests are inside at once
//! (running or waiting); one more is refused at once (503), never queued without bound.
//! A worker whose job panics answers 500 and is replaced by a fresh thread.

use crate::error::ApiError;
use crate::metrics::Metrics;
use crate::model::{SegmentOutput, SegmentRequest, Segmenter};
use axum::http::StatusCode;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;
use tokio::sync::oneshot;

pub type JobResult = Result<SegmentOutput, ApiError>;

struct Job {
    req: SegmentRequest,
    reply: oneshot::Sender<JobResult>,
}

struct Shared {
    rx: Mutex<Receiver<Job>>,
    segmenter: Arc<dyn Segmenter>,
    metrics: Arc<Metrics>,
    /// Requests inside the pool: waiting or running.
    inside: AtomicUsize,
    /// Worker threads alive (for the bounded join at shutdown).
    alive: Mutex<usize>,
    gone: Condvar,
}

/// Why a job was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    Full,
    ShuttingDown,
}

pub struct Pool {
    tx: Mutex<Option<SyncSender<Job>>>,
    shared: Arc<Shared>,
    capacity: usize,
}

impl Pool {
    pub fn new(segmenter: Arc<dyn Segmenter>, workers: usize, queue: usize, metrics: Arc<Metrics>) -> Pool {
        let workers = workers.max(1);
        let capacity = workers + queue;
        let (tx, rx) = sync_channel(capacity);
        metrics.workers.store(workers as i64, Ordering::Relaxed);
        metrics.queue_capacity.store(queue as i64, Ordering::Relaxed);
        let shared = Arc::new(Shared {
            rx: Mutex::new(rx),
            segmenter,
            metrics,
            inside: AtomicUsize::new(0),
            alive: Mutex::new(0),
            gone: Condvar::new(),
        });
        for id in 0..workers {
            spawn_worker(shared.clone(), id);
        }
        Pool { tx: Mutex::new(Some(tx)), shared, capacity }
    }

    /// Hands `req` to the pool; the answer arrives on the returned channel.
    pub fn submit(&self, req: SegmentRequest) -> Result<oneshot::Receiver<JobResult>, Refused> {
        let guard = self.tx.lock().unwrap_or_else(|e| e.into_inner());
        let Some(tx) = guard.as_ref() else { return Err(Refused::ShuttingDown) };
        let cap = self.capacity;
        if self.shared.inside.fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| (n < cap).then_some(n + 1)).is_err() {
            return Err(Refused::Full);
        }
        let (reply, rx) = oneshot::channel();
        self.shared.metrics.queue_depth.fetch_add(1, Ordering::Relaxed);
        // Never blocks: the channel holds `capacity` jobs and at most that many are inside.
        if tx.try_send(Job { req, reply }).is_err() {
            self.shared.metrics.queue_depth.fetch_sub(1, Ordering::Relaxed);
            self.shared.inside.fetch_sub(1, Ordering::AcqRel);
            return Err(Refused::ShuttingDown);
        }
        Ok(rx)
    }

    /// Refuses new jobs; the workers finish what is queued, then stop. Waits for them up to
    /// `wait`; returns whether all stopped.
    pub fn close(&self, wait: Duration) -> bool {
        self.tx.lock().unwrap_or_else(|e| e.into_inner()).take();
        let alive = self.shared.alive.lock().unwrap_or_else(|e| e.into_inner());
        let (alive, _) = self.shared.gone.wait_timeout_while(alive, wait, |n| *n > 0).unwrap_or_else(|e| e.into_inner());
        *alive == 0
    }
}

fn spawn_worker(shared: Arc<Shared>, id: usize) {
    *shared.alive.lock().unwrap_or_else(|e| e.into_inner()) += 1;
    let s = shared.clone();
    let spawned = std::thread::Builder::new().name(format!("uoais-worker-{id}")).spawn(move || worker(s, id));
    if let Err(e) = spawned {
        tracing::error!("cannot start model worker {id}: {e}");
        worker_gone(&shared);
    }
}

fn worker_gone(shared: &Shared) {
    *shared.alive.lock().unwrap_or_else(|e| e.into_inner()) -= 1;
    shared.gone.notify_all();
}

fn worker(shared: Arc<Shared>, id: usize) {
    loop {
        let job = shared.rx.lock().unwrap_or_else(|e| e.into_inner()).recv();
        let Ok(job) = job else { break };
        let m = &shared.metrics;
        m.queue_depth.fetch_sub(1, Ordering::Relaxed);
        if job.reply.is_closed() {
            // Its request timed out (or its client left) while it waited.
            m.abandoned.fetch_add(1, Ordering::Relaxed);
            shared.inside.fetch_sub(1, Ordering::AcqRel);
            continue;
        }
        m.busy.fetch_add(1, Ordering::Relaxed);
        let r = catch_unwind(AssertUnwindSafe(|| shared.segmenter.segment(&job.req)));
        m.busy.fetch_sub(1, Ordering::Relaxed);
        shared.inside.fetch_sub(1, Ordering::AcqRel);
        match r {
            Ok(r) => {
                let _ = job.reply.send(r);
            }
            Err(panic) => {
                let what = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into());
                tracing::error!("model worker {id} panicked ({what}); replacing it");
                let _ = job.reply.send(Err(ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    format!("the model worker failed on this request ({what}); it has been replaced"),
                )));
                m.worker_restarts.fetch_add(1, Ordering::Relaxed);
                // The replacement starts before this thread ends, so the pool never shrinks.
                spawn_worker(shared.clone(), id);
                break;
            }
        }
    }
    worker_gone(&shared);
}
