//! Fork safety. rayon's global pool does not survive fork(): its threads are gone in the child, and
//! the first parallel call there would wait for them forever (a DataLoader worker hangs). After a
//! fork, work runs in a pool the child makes for itself.

use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

static FORKED: AtomicBool = AtomicBool::new(false);
static CHILD_POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// Called by os.register_at_fork(after_in_child=...) from dualexpo/__init__.py.
#[pyfunction]
pub fn _after_fork_in_child() {
    FORKED.store(true, Ordering::SeqCst);
}

/// Runs `f` in rayon's global pool, or after a fork in this process's own pool.
pub fn pooled<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    if !FORKED.load(Ordering::Relaxed) {
        return f();
    }
    let pid = std::process::id();
    let pool = {
        let mut slot = CHILD_POOL.lock().unwrap_or_else(|e| e.into_inner());
        match &*slot {
            Some((p, pool)) if *p == pid => Some(pool.clone()),
            _ => {
                // A pool inherited from a parent process has no threads here: leak it, never join.
                if let Some(old) = slot.take() {
                    std::mem::forget(old);
                }
                let n = std::thread::available_parallelism().map_or(1, |n| n.get());
                let made = rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .ok()
                    .map(Arc::new);
                if let Some(p) = &made {
                    *slot = Some((pid, p.clone()));
                }
                made
            }
        }
    };
    match pool {
        Some(p) => p.install(f),
        // No threads to be had: a pool of this thread alone.
        None => match rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .use_current_thread()
            .build()
        {
            Ok(p) => p.install(f),
            Err(_) => f(),
        },
    }
}
