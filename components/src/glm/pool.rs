//! This thread's spare buffers for the fits' passes and derivatives (`glm`), so that a fit does
//! not ask the allocator for fresh pages: glibc returns large freed blocks to the system, and
//! touching new pages again cost about a tenth of an EM iteration at 5000 samples.
//!
//! A buffer is handed out zeroed (or empty), so a result never depends on what a buffer held
//! before: the pool changes no bit, only where the memory comes from.

use std::cell::RefCell;

use nalgebra::DMatrix;

/// At most this many spare buffers per thread (a fit holds about 15 at once); a returned buffer
/// beyond it is freed.
const KEEP: usize = 24;
/// A returned buffer with room for more values than this (8 MiB) is freed, so that a thread
/// holds at most 192 MiB of spares and not the memory of one very large fit.
const KEEP_CAPACITY: usize = 1 << 20;

thread_local! {
    static SPARE: RefCell<Vec<Vec<f64>>> = const { RefCell::new(Vec::new()) };
}

/// An empty buffer with room for `len` values: the smallest spare one that has the room, else
/// the largest spare one (which grows), else a new one.
pub(super) fn empty(len: usize) -> Vec<f64> {
    let spare = SPARE.with(|spare| {
        let mut spare = spare.borrow_mut();
        let fits = (0..spare.len())
            .filter(|&i| spare[i].capacity() >= len)
            .min_by_key(|&i| spare[i].capacity());
        let pick = fits.or_else(|| (0..spare.len()).max_by_key(|&i| spare[i].capacity()));
        pick.map(|i| spare.swap_remove(i))
    });
    match spare {
        Some(mut v) => {
            v.clear();
            v.reserve_exact(len);
            v
        }
        None => Vec::with_capacity(len),
    }
}

/// `len` zeros.
pub(super) fn zeros(len: usize) -> Vec<f64> {
    let mut v = empty(len);
    v.resize(len, 0.0);
    v
}

/// An `nrows × ncols` matrix of zeros.
pub(super) fn matrix(nrows: usize, ncols: usize) -> DMatrix<f64> {
    DMatrix::from_vec(nrows, ncols, zeros(nrows * ncols))
}

/// Returns `v` to this thread's spares.
pub(super) fn give(v: Vec<f64>) {
    if v.capacity() == 0 || v.capacity() > KEEP_CAPACITY {
        return;
    }
    // During the thread's exit the pool may already be gone: the buffer is then simply freed.
    let _ = SPARE.try_with(|spare| {
        let mut spare = spare.borrow_mut();
        if spare.len() < KEEP {
            spare.push(v);
        }
    });
}

/// Returns the storage of `m` to this thread's spares, leaving an empty matrix.
pub(super) fn give_matrix(m: &mut DMatrix<f64>) {
    give(std::mem::replace(m, DMatrix::zeros(0, 0)).data.into());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reused_buffer_comes_back_zeroed_and_with_room() {
        let mut v = zeros(1000);
        v.iter_mut().for_each(|x| *x = f64::NAN);
        let capacity = v.capacity();
        give(v);
        let w = zeros(800);
        assert_eq!(w.len(), 800);
        assert!(w.capacity() >= capacity.min(800));
        assert!(w.iter().all(|x| x.to_bits() == 0));
        let mut m = matrix(30, 4);
        m.fill(3.0);
        give_matrix(&mut m);
        assert_eq!(m.shape(), (0, 0));
        assert!(matrix(10, 5).iter().all(|x| x.to_bits() == 0));
        assert!(empty(7).is_empty());
    }

    #[test]
    fn the_pool_keeps_a_bounded_number_of_buffers() {
        for _ in 0..2 * KEEP {
            give(vec![1.0; 4]);
        }
        assert!(SPARE.with(|s| s.borrow().len()) <= KEEP);
        SPARE.with(|s| s.borrow_mut().clear());
        give(Vec::with_capacity(KEEP_CAPACITY + 1));
        assert_eq!(SPARE.with(|s| s.borrow().len()), 0);
    }
}
