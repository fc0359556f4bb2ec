//! Progress on long work: a bar with ETA on a terminal, silent otherwise
//! (indicatif hides itself when stderr is not a terminal); and stopping it
//! cleanly on Ctrl-C.

use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressStyle};

pub fn bar(total: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed_precise}, ETA {eta})",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// The shell's convention for a process ended by SIGINT.
pub const INTERRUPTED_EXIT: u8 = 130;

/// Installs the handler whose first Ctrl-C (SIGINT, SIGTERM or SIGHUP) sets
/// the returned flag: long work then stops after the current `unit` (a
/// bake's view, a movie's frame) and tidies up. A second one ends the
/// process at once.
pub fn stop_on_interrupt(unit: &'static str) -> &'static AtomicBool {
    static STOP: AtomicBool = AtomicBool::new(false);
    let installed = ctrlc::set_handler(move || {
        if STOP.swap(true, Ordering::Relaxed) {
            std::process::exit(INTERRUPTED_EXIT.into());
        }
        eprintln!("\ninterrupted: stopping after the current {unit}");
    });
    // Without a handler the default applies (the process ends at once):
    // the output then reads as incomplete, nothing else is lost.
    if let Err(e) = installed {
        eprintln!("warning: no Ctrl-C handler ({e}); an interrupted run leaves its .partial file");
    }
    &STOP
}

/// Work stopped by Ctrl-C (exit status [`INTERRUPTED_EXIT`]).
#[derive(Debug)]
pub struct Interrupted(pub String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}
