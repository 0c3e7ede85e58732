//! `uoais` command line: a thin layer over the library; each subcommand lives in `cli/`.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    keep_freed_memory();
    cli::init_tracing();
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Every conv and tensor op allocates buffers of 0.1–100 MB; glibc serves those with fresh
/// mmaps by default, so each one costs page faults and kernel zeroing again (8 % of a
/// depth-small training step in `perf`). Kept in the heap for reuse, the depth-small training
/// iteration was ≈ 5 % faster on average over six alternated pairs (noisy: −12 % to +0 %), peak
/// RSS +2 %.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; it runs before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}
