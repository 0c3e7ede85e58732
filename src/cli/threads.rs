//! `--threads`: how many CPU threads candle and rayon use. The library reads no environment
//! variable, but candle itself does: this is the one place the CLI sets them.

use anyhow::Result;

/// More threads than this many per core only make candle's spin-waiting pools fight.
const MAX_THREADS_PER_CORE: usize = 4;

/// Makes candle use `n` threads. What decides candle 0.11's CPU threading:
/// * `gemm` (matmul, hence every conv) gets `candle_core::utils::get_num_threads()` workers,
///   which reads `RAYON_NUM_THREADS` on every call (else the number of physical cores), and
///   runs them on rayon's global pool;
/// * elementwise ops run on candle's own spin-waiting "barrier pool", sized once from
///   `CANDLE_NUM_THREADS`, else `RAYON_NUM_THREADS`;
/// * the other parallel kernels use rayon's global pool.
///
/// So this sets `RAYON_NUM_THREADS` and builds the global pool with `n` threads; call it before
/// any tensor work. An existing `CANDLE_NUM_THREADS` is left alone: on a machine shared with
/// other jobs, `CANDLE_NUM_THREADS=1` avoids the barrier pool's spin-waiting and was faster.
pub fn set_threads(n: usize) -> Result<()> {
    let cores = std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1);
    if n == 0 {
        anyhow::bail!("--threads must be at least 1");
    }
    if n > MAX_THREADS_PER_CORE * cores {
        anyhow::bail!("--threads {n}: this machine has {cores} cores; give at most {} (candle spin-waits on every thread it starts)", MAX_THREADS_PER_CORE * cores);
    }
    std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .map_err(|e| anyhow::anyhow!("cannot configure the rayon pool for {n} threads: {e}"))?;
    let got = candle_core::utils::get_num_threads();
    if got != n {
        anyhow::bail!("candle reports {got} threads after asking for {n}");
    }
    Ok(())
}

/// The elementwise thread count candle will use (`CANDLE_NUM_THREADS`, else `RAYON_NUM_THREADS`).
pub fn elementwise_threads() -> String {
    std::env::var("CANDLE_NUM_THREADS")
        .or_else(|_| std::env::var("RAYON_NUM_THREADS"))
        .unwrap_or_else(|_| "default".into())
}
