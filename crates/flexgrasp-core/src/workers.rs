//! How the core runs work that splits into independent pieces (the grasp hierarchy's build, the
//! grasp searches' rays and fingers' checks, the ranking's first bounds). The core starts no
//! threads, as the browser's WebAssembly has none: a caller that has them passes a [`Workers`]
//! that may run two pieces at once (the CLI's rayon pool), and [`OneThread`] runs them one after
//! the other. Work split this way gives the same
//! result bit for bit however it is run.

/// Runs pieces of work, possibly at once.
pub trait Workers: Sync {
    /// Threads that may run pieces at once (1 for [`OneThread`]): callers split their work into
    /// a few pieces per thread, and not at all for one.
    fn threads(&self) -> usize;

    /// Runs `a` and `b`, possibly at once, and returns when both have finished.
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send));
}

/// Every piece on the caller's thread, one after the other (the default, and all the browser
/// has).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OneThread;

impl Workers for OneThread {
    fn threads(&self) -> usize {
        1
    }

    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        a();
        b();
    }
}

/// Fills `out` piece by piece with `fill(start, piece)`, `start` being the piece's first index
/// in `out`: one piece for one thread, else pieces of about a quarter of a thread's share (for
/// balance: between that and twice it), of at least `min_piece` items.
pub(crate) fn fill_pieces<T: Send>(
    workers: &dyn Workers,
    out: &mut [T],
    min_piece: usize,
    fill: &(dyn Fn(usize, &mut [T]) + Sync),
) {
    let threads = workers.threads();
    if threads <= 1 {
        fill(0, out);
        return;
    }
    let piece = (out.len() / threads.saturating_mul(4))
        .max(min_piece)
        .max(1);
    fill_from(workers, out, 0, piece, fill);
}

/// Whether `len` items in pieces of at least `min_piece` are one piece for `workers` (one
/// thread, or too few items for two pieces).
pub(crate) fn one_piece(workers: &dyn Workers, len: usize, min_piece: usize) -> bool {
    workers.threads() <= 1 || len < 2 * min_piece
}

/// `from.iter().map(item)` collected, in pieces as [`fill_pieces`] (the slots filled with
/// `T::default()` before; as one piece, collected directly).
pub(crate) fn map_pieces<S: Sync, T: Send + Clone + Default, F: Fn(&S) -> T + Sync>(
    workers: &dyn Workers,
    from: &[S],
    min_piece: usize,
    item: &F,
) -> Vec<T> {
    if one_piece(workers, from.len(), min_piece) {
        return from.iter().map(item).collect();
    }
    let mut out = vec![T::default(); from.len()];
    fill_pieces(workers, &mut out, min_piece, &|start, piece| {
        for (slot, value) in piece.iter_mut().zip(&from[start..]) {
            *slot = item(value);
        }
    });
    out
}

/// Sets `out[slot(item)]` to `value(item, state)` for every item of `from`, in pieces as
/// [`fill_pieces`], each piece with a `state` of its own from `state()` (a search's cast
/// state). As one piece (one thread, or too few items) the values go straight into `out`; in
/// pieces they fill a buffer in `from`'s order, scattered into `out` after.
pub(crate) fn scatter_pieces<S, T, C>(
    workers: &dyn Workers,
    from: &[S],
    min_piece: usize,
    out: &mut [T],
    slot: impl Fn(&S) -> usize + Sync,
    state: impl Fn() -> C + Sync,
    value: impl Fn(&S, &mut C) -> T + Sync,
) where
    S: Sync,
    T: Send + Clone + Default,
{
    if one_piece(workers, from.len(), min_piece) {
        let mut state = state();
        for item in from {
            out[slot(item)] = value(item, &mut state);
        }
        return;
    }
    let mut buffer = vec![T::default(); from.len()];
    fill_pieces(workers, &mut buffer, min_piece, &|start, piece| {
        let mut state = state();
        for (entry, item) in piece.iter_mut().zip(&from[start..]) {
            *entry = value(item, &mut state);
        }
    });
    for (item, entry) in from.iter().zip(buffer) {
        out[slot(item)] = entry;
    }
}

/// [`fill_pieces`] for `out` starting at `start`, halved while at least twice `piece` long.
fn fill_from<T: Send>(
    workers: &dyn Workers,
    out: &mut [T],
    start: usize,
    piece: usize,
    fill: &(dyn Fn(usize, &mut [T]) + Sync),
) {
    if out.len() < 2 * piece {
        fill(start, out);
        return;
    }
    let middle = out.len() / 2;
    let (left, right) = out.split_at_mut(middle);
    workers.join(
        &mut || fill_from(workers, left, start, piece, fill),
        &mut || fill_from(workers, right, start + middle, piece, fill),
    );
}

/// Workers for tests that pretend to have four threads: the pieces run one after the other,
/// the second first (so that work relying on their order would show), and the joins are counted.
#[cfg(test)]
#[derive(Debug, Default)]
pub(crate) struct PretendThreads {
    pub(crate) joins: std::sync::atomic::AtomicUsize,
}

#[cfg(test)]
impl Workers for PretendThreads {
    fn threads(&self) -> usize {
        4
    }

    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        self.joins
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        b();
        a();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pieces_cover_every_item_once_at_its_index() {
        for len in [0, 1, 7, 100, 1000] {
            let workers = PretendThreads::default();
            let mut out = vec![usize::MAX; len];
            let pieces = AtomicUsize::new(0);
            fill_pieces(&workers, &mut out, 10, &|start, piece| {
                pieces.fetch_add(1, Ordering::Relaxed);
                assert!(
                    piece.len() >= len.min(10),
                    "{len}: piece of {}",
                    piece.len()
                );
                for (at, slot) in piece.iter_mut().enumerate() {
                    assert_eq!(*slot, usize::MAX, "written twice");
                    *slot = start + at;
                }
            });
            assert_eq!(out, (0..len).collect::<Vec<_>>(), "{len}");
            let pieces = pieces.load(Ordering::Relaxed);
            assert_eq!(pieces, workers.joins.load(Ordering::Relaxed) + 1, "{len}");
            if len == 1000 {
                // A quarter of a thread's share is 1000 / 16 = 62: halved while 124 or more.
                assert_eq!(pieces, 16);
            }
        }
        let from: Vec<usize> = (0..1000).rev().collect();
        let workers = PretendThreads::default();
        let mapped = map_pieces(&workers, &from, 10, &|&x| 3 * x);
        assert!(workers.joins.load(Ordering::Relaxed) > 0);
        assert_eq!(mapped, from.iter().map(|&x| 3 * x).collect::<Vec<_>>());
        // Scattered by value: out[x] = x + 1, each piece counting its items in its own state.
        for workers in [&PretendThreads::default() as &dyn Workers, &OneThread] {
            let mut out = vec![0; 1000];
            let states = AtomicUsize::new(0);
            scatter_pieces(
                workers,
                &from,
                10,
                &mut out,
                |&x| x,
                || states.fetch_add(1, Ordering::Relaxed),
                |&x, _| x + 1,
            );
            assert_eq!(out, (1..=1000).collect::<Vec<_>>());
            let expected = if workers.threads() == 1 { 1 } else { 16 };
            assert_eq!(states.load(Ordering::Relaxed), expected);
        }
        let mut one = vec![0; 100];
        let calls = AtomicUsize::new(0);
        fill_pieces(&OneThread, &mut one, 1, &|start, piece| {
            calls.fetch_add(1, Ordering::Relaxed);
            assert_eq!((start, piece.len()), (0, 100));
        });
        assert_eq!(calls.load(Ordering::Relaxed), 1);
    }
}
