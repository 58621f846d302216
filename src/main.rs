//! The `parkdiffusion` command line: simulate | inspect | samples | train | eval | report | bench
//! | serve | openapi.

mod cli;

use clap::Parser;

/// The model allocates and frees many tensors of a few hundred kilobytes per prediction; glibc
/// maps and unmaps each from the kernel (a page fault per page), mimalloc reuses them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    // Small matmuls run faster on one thread (measured with `bench`): candle's matmuls read
    // RAYON_NUM_THREADS, so it is set to 1 while rayon's own pool keeps every core for the
    // parallel work across samples. An explicit setting wins.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // Safety: no other thread exists yet.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let _ = rayon::ThreadPoolBuilder::new().num_threads(cores).build_global();
    }
    let args = cli::Cli::parse();
    if let Err(e) = cli::run(args) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
