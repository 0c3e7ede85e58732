//! Running the service: [`serve`] on a bound listener until a shutdown future resolves, and
//! [`RunningServer`] (its own runtime on a thread) for tests and the benchmark.

use crate::http::{router, AppState};
use crate::metrics::Metrics;
use crate::model::Segmenter;
use crate::pool::Pool;
use anyhow::{Context, Result};
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Model workers (requests run at once).
    pub workers: usize,
    /// Requests that may wait for a worker; one more is answered 503.
    pub queue: usize,
    /// Longest time from a request's arrival to its answer (504 past it).
    pub request_timeout: Duration,
    /// Largest request body (413 past it).
    pub max_body_bytes: usize,
    /// When set, every endpoint but `/healthz` needs `Authorization: Bearer <token>`.
    pub token: Option<String>,
    /// Async runtime threads (the HTTP side; the model runs on the workers).
    pub io_threads: usize,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            workers: 1,
            queue: 4,
            request_timeout: Duration::from_secs(60),
            max_body_bytes: 32 << 20,
            token: None,
            io_threads: 2,
        }
    }
}

/// Serves on `listener` until `shutdown` resolves; then refuses new connections, lets the
/// requests in flight finish, stops the workers and returns.
pub async fn serve(
    listener: tokio::net::TcpListener,
    segmenter: Arc<dyn Segmenter>,
    opts: ServeOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<()> {
    let metrics = Arc::new(Metrics::default());
    let pool = Pool::new(segmenter.clone(), opts.workers, opts.queue, metrics.clone());
    let wait = opts.request_timeout;
    let st = Arc::new(AppState { pool, segmenter, metrics, opts });
    axum::serve(listener, router(st.clone())).with_graceful_shutdown(shutdown).await.context("the HTTP server failed")?;
    if !st.pool.close(wait) {
        tracing::warn!("some model workers were still busy at shutdown");
    }
    Ok(())
}

/// Resolves on SIGINT (Ctrl-C) or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// A server on its own thread and runtime.
pub struct RunningServer {
    pub addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<Result<()>>>,
}

impl RunningServer {
    /// Binds `addr` (port 0: any free port; see [`RunningServer::addr`]) and starts serving.
    pub fn start(addr: SocketAddr, segmenter: Arc<dyn Segmenter>, opts: ServeOptions) -> Result<RunningServer> {
        let std_listener = std::net::TcpListener::bind(addr).with_context(|| format!("cannot listen on {addr}"))?;
        std_listener.set_nonblocking(true)?;
        let addr = std_listener.local_addr()?;
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(opts.io_threads.max(1)).enable_all().build()?;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new().name("uoais-serve".into()).spawn(move || {
            rt.block_on(async move {
                let listener = tokio::net::TcpListener::from_std(std_listener)?;
                serve(listener, segmenter, opts, async move {
                    let _ = stopped.await;
                })
                .await
            })
        })?;
        Ok(RunningServer { addr, stop: Some(stop), thread: Some(thread) })
    }

    /// Starts the graceful shutdown without waiting for it.
    pub fn begin_shutdown(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
    }

    /// Shuts down gracefully and waits until the server has stopped.
    pub fn shutdown(mut self) -> Result<()> {
        self.begin_shutdown();
        self.join()
    }

    fn join(&mut self) -> Result<()> {
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| anyhow::anyhow!("the server thread panicked"))?,
            None => Ok(()),
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        self.begin_shutdown();
        let _ = self.join();
    }
}
