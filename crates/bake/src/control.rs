//! How a long bake runs: worker threads, progress reports and cancellation, and the
//! deterministic parallel loop every stage shares.
//!
//! Rule: work is split into fixed chunks and results are stored by index, so what a
//! stage computes never depends on the thread count or on which thread ran a chunk.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use crate::BakeError;

/// Items per work chunk: small enough to balance two threads, large enough that the
/// shared counter is not contended.
const CHUNK: usize = 8;

/// How a long bake runs: threads, progress, cancellation.
#[derive(Clone, Copy, Default)]
pub struct BakeControl<'a> {
    /// Worker threads; 0 = one per available core. The result does not depend on it.
    pub threads: usize,
    /// Called from the calling thread about ten times a second while probes are traced.
    pub progress: Option<&'a dyn Fn(Progress)>,
    /// Set (e.g. by a Ctrl-C handler) to stop early with [`BakeError::Cancelled`].
    pub cancel: Option<&'a AtomicBool>,
}

impl core::fmt::Debug for BakeControl<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("BakeControl")
            .field("threads", &self.threads)
            .field("progress", &self.progress.is_some())
            .field("cancel", &self.cancel)
            .finish()
    }
}

impl BakeControl<'_> {
    /// Whether the bake has been asked to stop.
    pub fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    /// Reports progress, when someone listens.
    pub fn report(&self, progress: Progress) {
        if let Some(report) = self.progress {
            report(progress);
        }
    }
}

/// Where a bake stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Which pass: "probes", "relocation", "gradients", a level of an octree, ...
    pub stage: &'static str,
    /// Items finished.
    pub done: usize,
    /// Items in this pass.
    pub total: usize,
    /// Rays traced so far in this pass (shadow rays included).
    pub rays: u64,
    /// Time in this pass.
    pub elapsed: Duration,
}

/// Runs `f(index)` for every index below `n` on `control.threads` threads in fixed
/// chunks (`f` returns a result and the rays it traced), reporting progress from the
/// calling thread; results in index order, so independent of the thread count.
pub(crate) fn parallel_map<T: Send>(
    n: usize,
    control: BakeControl<'_>,
    stage: &'static str,
    f: impl Fn(usize) -> (T, u64) + Sync,
) -> Result<Vec<T>, BakeError> {
    let threads = match control.threads {
        0 => std::thread::available_parallelism().map_or(1, |t| t.get()),
        t => t,
    }
    .min(n.div_ceil(CHUNK))
    .max(1);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let rays = AtomicU64::new(0);
    let stop = AtomicBool::new(false);
    // Counted before each worker wakes the caller, so the caller never waits on a worker
    // that has already said it is done.
    let finished = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Vec<T>)>> = Mutex::new(Vec::new());
    let start = Instant::now();
    std::thread::scope(|scope| {
        let main = std::thread::current();
        let mut workers = Vec::with_capacity(threads);
        for _ in 0..threads {
            let main = main.clone();
            workers.push(scope.spawn(|| {
                let main = main;
                let mut mine = Vec::new();
                loop {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let c = next.fetch_add(1, Ordering::Relaxed);
                    let first = c * CHUNK;
                    if first >= n {
                        break;
                    }
                    let chunk: Vec<T> = (first..(first + CHUNK).min(n))
                        .map(|s| {
                            let (t, traced) = f(s);
                            rays.fetch_add(traced, Ordering::Relaxed);
                            t
                        })
                        .collect();
                    done.fetch_add(chunk.len(), Ordering::Relaxed);
                    mine.push((first, chunk));
                }
                results
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .extend(mine);
                finished.fetch_add(1, Ordering::Release);
                main.unpark();
            }));
        }
        loop {
            if control.cancelled() {
                stop.store(true, Ordering::Relaxed);
            }
            control.report(Progress {
                stage,
                done: done.load(Ordering::Relaxed),
                total: n,
                rays: rays.load(Ordering::Relaxed),
                elapsed: start.elapsed(),
            });
            if finished.load(Ordering::Acquire) == workers.len() {
                break;
            }
            std::thread::park_timeout(Duration::from_millis(100));
        }
    });
    if stop.load(Ordering::Relaxed) {
        return Err(BakeError::Cancelled);
    }
    let mut chunks = results.into_inner().unwrap_or_else(|e| e.into_inner());
    chunks.sort_by_key(|c| c.0);
    let out: Vec<T> = chunks.into_iter().flat_map(|c| c.1).collect();
    debug_assert_eq!(out.len(), n);
    Ok(out)
}
