//! Moving buffers across the boundary: each side fills [`Output`]s from its own `Vec`s and frees
//! only the `Output`s it filled; borrowed arguments are copied into owned values on arrival.

#![allow(unsafe_code)]

use std::mem::ManuallyDrop;

use nalgebra::DMatrix;

use super::abi::{Floats, Mat, Output, OwnedBytes, OwnedFloats, Str};

/// Puts numbers (a `rows × cols` column-major matrix, or a vector with `rows = len, cols = 1`)
/// into `out`, transferring ownership to whoever frees `out` with this binary's [`release`].
pub fn put_floats(out: &mut Output, values: Vec<f64>, rows: usize, cols: usize) {
    let mut v = ManuallyDrop::new(values);
    out.floats = OwnedFloats {
        ptr: v.as_mut_ptr(),
        len: v.len(),
        cap: v.capacity(),
    };
    out.rows = rows;
    out.cols = cols;
}

/// Puts text into `out`.
pub fn put_text(out: &mut Output, text: String) {
    let mut v = ManuallyDrop::new(text.into_bytes());
    out.text = OwnedBytes {
        ptr: v.as_mut_ptr(),
        len: v.len(),
        cap: v.capacity(),
    };
}

/// Frees the buffers of an `Output` that this binary filled with [`put_floats`] / [`put_text`],
/// and empties it.
///
/// # Safety
/// `out` must point to an `Output` whose buffers were filled by this binary (or are null).
pub unsafe fn release(out: *mut Output) {
    if out.is_null() {
        return;
    }
    // SAFETY: the caller guarantees `out` is valid and its buffers came from `Vec`s of this
    // binary's allocator, taken apart by `put_floats` / `put_text`.
    unsafe {
        let o = &mut *out;
        if !o.floats.ptr.is_null() {
            drop(Vec::from_raw_parts(
                o.floats.ptr,
                o.floats.len,
                o.floats.cap,
            ));
        }
        if !o.text.ptr.is_null() {
            drop(Vec::from_raw_parts(o.text.ptr, o.text.len, o.text.cap));
        }
        *o = Output::empty();
    }
}

/// Copies the numbers of an `Output` filled by the other side.
///
/// # Safety
/// The buffer must be valid for `len` values (or null with `len = 0`).
pub unsafe fn read_floats(out: &Output) -> Vec<f64> {
    if out.floats.ptr.is_null() || out.floats.len == 0 {
        return Vec::new();
    }
    // SAFETY: guaranteed by the caller.
    unsafe { std::slice::from_raw_parts(out.floats.ptr, out.floats.len).to_vec() }
}

/// Copies the text of an `Output` filled by the other side (invalid UTF-8 is replaced).
///
/// # Safety
/// The buffer must be valid for `len` bytes (or null with `len = 0`).
pub unsafe fn read_text(out: &Output) -> String {
    if out.text.ptr.is_null() || out.text.len == 0 {
        return String::new();
    }
    // SAFETY: guaranteed by the caller.
    let bytes = unsafe { std::slice::from_raw_parts(out.text.ptr, out.text.len) };
    String::from_utf8_lossy(bytes).into_owned()
}

/// The outputs of one call, copied out of the [`Output`] the other side filled.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// The numbers (`rows × cols`, column-major, or a vector).
    pub floats: Vec<f64>,
    /// Rows of `floats`.
    pub rows: usize,
    /// Columns of `floats`.
    pub cols: usize,
    /// The text (a message or JSON).
    pub text: String,
    /// The scalar.
    pub scalar: f64,
    /// The flag.
    pub flag: u32,
}

/// Copies an `Output` filled by the other side, then hands it back to that side's `free`.
///
/// # Safety
/// `out` must have been filled, per the ABI, by the side whose `free` this is.
pub unsafe fn take(out: &mut Output, free: unsafe extern "C" fn(*mut Output)) -> Reply {
    let reply = Reply {
        // SAFETY: guaranteed by the caller: the buffers are valid for their lengths.
        floats: unsafe { read_floats(out) },
        rows: out.rows,
        cols: out.cols,
        text: unsafe { read_text(out) },
        scalar: out.scalar,
        flag: out.flag,
    };
    // SAFETY: the side that filled `out` frees it.
    unsafe { free(out) };
    reply
}

/// The string of a borrowed argument.
///
/// # Safety
/// `s` must be valid for `len` bytes while the returned value is used (or null with `len = 0`).
pub unsafe fn str_arg<'a>(s: Str) -> Result<&'a str, String> {
    if s.ptr.is_null() || s.len == 0 {
        return Ok("");
    }
    // SAFETY: guaranteed by the caller.
    let bytes = unsafe { std::slice::from_raw_parts(s.ptr, s.len) };
    std::str::from_utf8(bytes).map_err(|e| format!("a string argument is not UTF-8: {e}"))
}

/// The values of a borrowed vector argument.
///
/// # Safety
/// `f` must be valid for `len` values while the returned slice is used (or null with `len = 0`).
pub unsafe fn floats_arg<'a>(f: Floats) -> &'a [f64] {
    if f.ptr.is_null() || f.len == 0 {
        return &[];
    }
    // SAFETY: guaranteed by the caller.
    unsafe { std::slice::from_raw_parts(f.ptr, f.len) }
}

/// A copy of a borrowed matrix argument.
///
/// # Safety
/// `m` must be valid for `rows · cols` values (or null with a zero dimension).
pub unsafe fn mat_arg(m: Mat) -> DMatrix<f64> {
    if m.ptr.is_null() || m.rows == 0 || m.cols == 0 {
        return DMatrix::zeros(m.rows, m.cols);
    }
    // SAFETY: guaranteed by the caller.
    let data = unsafe { std::slice::from_raw_parts(m.ptr, m.rows * m.cols) };
    DMatrix::from_column_slice(m.rows, m.cols, data)
}
