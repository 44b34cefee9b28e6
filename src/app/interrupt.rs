//! Ctrl-C and SIGTERM: one process-wide flag that long work (a training, a Slurm study being
//! followed) polls between steps, stopping cleanly with its state saved.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by the Ctrl-C / SIGTERM handler; the trainer stops after the current iteration.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler (once per process).
pub fn install_interrupt_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // SIGINT and SIGTERM (the `termination` feature) alike. Failing to install it (e.g.
        // another handler exists) only loses the graceful stop.
        if let Err(e) = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst)) {
            eprintln!("warning: Ctrl-C handler not installed: {e}");
        }
    });
}

/// Whether Ctrl-C or SIGTERM arrived since [`install_interrupt_handler`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}
