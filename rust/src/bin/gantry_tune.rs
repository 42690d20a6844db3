//! `gantry-tune`: the Python-free command line (gantry_rs::cli); SIGINT
//! and SIGTERM interrupt a tuning run after its current iteration, with its
//! checkpoint written.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

fn main() -> ExitCode {
    let stop = Arc::new(AtomicBool::new(false));
    {
        let s = stop.clone();
        let _ = ctrlc::set_handler(move || s.store(true, Ordering::SeqCst));
    }
    ExitCode::from(gantry_rs::cli::run(std::env::args_os(), stop))
}
