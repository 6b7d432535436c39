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

/// The text of a caught panic's payload.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".to_owned())
}

/// Runs the core call `f` in rayon's global pool (or after a fork in this process's own pool),
/// under a guard: a panic in it or in any of its worker threads (a bug) comes back as
/// `Error::Internal`, which the bindings raise as a DualExpoError, never as a PanicException (a
/// BaseException that `except Exception` would not catch).
pub fn pooled<T: Send>(
    f: impl FnOnce() -> dualexpo_core::Result<T> + Send,
) -> dualexpo_core::Result<T> {
    let guarded = move || {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|p| {
            Err(dualexpo_core::Error::Internal {
                arg: "the core".to_owned(),
                what: panic_text(p.as_ref()),
            })
        })
    };
    run_pooled(guarded)
}

fn run_pooled<T: Send>(f: impl FnOnce() -> T + Send) -> T {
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

/// Panics inside the guard, on a worker thread: the test that a panic comes back as a DualExpoError.
#[pyfunction]
pub fn _panic_selftest(py: Python<'_>) -> PyResult<()> {
    use rayon::prelude::*;
    py.detach(|| {
        pooled(|| {
            (0..64).into_par_iter().for_each(|i| {
                if i == 63 {
                    panic!("the guard's self-test");
                }
            });
            Ok(())
        })
    })
    .map_err(crate::errors::core_err)
}
