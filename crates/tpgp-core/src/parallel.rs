//! Independent pieces of offline work on every core: the frames' local policies and the fold
//! refits of training, the rollouts of an evaluation. Each piece is deterministic on its own
//! and results come back in input order, so the outcome is the same on any number of cores.
//! Never used by the real-time step.

use std::num::NonZeroUsize;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::thread;

/// Environment variable capping the worker threads (at least 1); unset or unreadable, every
/// core the process may use.
pub const THREADS_VAR: &str = "TPGP_THREADS";

/// Worker threads [`map`] uses: [`THREADS_VAR`] if set to a positive number, else the
/// available parallelism.
pub fn threads() -> usize {
    match std::env::var(THREADS_VAR).ok().and_then(|v| v.trim().parse::<usize>().ok()) {
        Some(n) if n > 0 => n,
        _ => thread::available_parallelism().map_or(1, NonZeroUsize::get),
    }
}

/// `f` applied to every item on up to [`threads`] threads; results in the order of `items`.
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    map_with(threads(), items, f)
}

/// [`map`] on at most `workers` threads, the calling one included. Items are handed out one
/// at a time (their costs differ). A thread the system refuses to start leaves its share to
/// the others.
pub fn map_with<T: Sync, R: Send>(
    workers: usize,
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let workers = workers.clamp(1, items.len().max(1));
    if workers == 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(item) = items.get(i) else { break };
            done.push((i, f(item)));
        }
        done
    };
    let mut results: Vec<(usize, R)> = thread::scope(|s| {
        let helpers: Vec<_> = (1..workers)
            .filter_map(|_| thread::Builder::new().spawn_scoped(s, work).ok())
            .collect();
        let mut all = work();
        for h in helpers {
            // A panic in `f` is a bug; carry it to the caller as if `f` ran here.
            all.extend(h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        }
        all
    });
    results.sort_unstable_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_keep_input_order_on_any_number_of_threads() {
        let items: Vec<u64> = (0..37).collect();
        let f = |&x: &u64| (0..=x * 1000).fold(x, |a, b| a.wrapping_mul(31).wrapping_add(b));
        let serial: Vec<u64> = items.iter().map(f).collect();
        for workers in [0, 1, 2, 3, 8, 100] {
            assert_eq!(map_with(workers, &items, f), serial, "{workers} workers");
        }
        assert!(map_with(4, &[] as &[u64], f).is_empty());
    }
}
