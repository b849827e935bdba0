//! The Gram matrix XᵀX of the dual's Hessian (Σ_i ŵ_i Δφ_i Δφ_iᵀ, with X the rows √ŵ_i Δφ_i),
//! computed as its lower block triangle and mirrored: a symmetric rank-k update made of GEMM
//! calls, with every bit of `x.transpose() * x`.
//!
//! Why blocks and not one product: XᵀX is symmetric, so one product does almost twice the
//! arithmetic it needs (N m² multiply–adds against N m (m + 1) / 2). BLAS has `dsyrk` for this;
//! the project's dense products go through nalgebra to `matrixmultiply`, which has no symmetric
//! update, so the update is made of its GEMM calls on the block columns of the lower triangle.
//!
//! Why the bits are the same: `matrixmultiply` forms each entry of a product as one chain of
//! multiply–adds over the inner dimension (here the N samples), cut into panels of a size that
//! depends on the inner dimension alone; where an entry sits in the output, and how many rows and
//! columns the product has, changes neither the chain nor the panels. So a block of XᵀX computed
//! alone equals that block of the whole product, provided that both go through `matrixmultiply`
//! (nalgebra hands it every product whose every side exceeds [`GEMM_MIN_SIDE`] − 1). Every block
//! here has at least [`GEMM_MIN_SIDE`] rows and columns, and a matrix too narrow for two such
//! blocks takes the one product. The test below checks the bits on both sides of each threshold.

use nalgebra::{DMatrix, DMatrixView, Dyn};
use rayon::prelude::*;

/// nalgebra multiplies matrices whose every side is at least this with `matrixmultiply`'s GEMM
/// (below, with its own loops, whose rounding differs).
pub const GEMM_MIN_SIDE: usize = 6;

/// Width of the block columns of the lower triangle. Narrower blocks skip more of the upper
/// triangle (the work is m²/2 + m·width/2 multiply–adds per sample) but repack the rows below
/// them more often; 16 is four of `matrixmultiply`'s 4-column micro-tiles.
const BLOCK: usize = 16;

/// Xᵀ of the column-major `N × m` matrix X as a strided view of X's storage (element (j, i) of
/// Xᵀ is element (i, j) of X, at j · N + i): GEMM packs the same numbers from either layout.
fn transposed(x: &DMatrix<f64>) -> DMatrixView<'_, f64, Dyn, Dyn> {
    let (n, m) = x.shape();
    DMatrixView::from_slice_with_strides(x.as_slice(), m, n, n, 1)
}

/// XᵀX of an `N × m` matrix, with the bits of `x.transpose() * x`.
pub fn gram(x: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, m) = x.shape();
    if n < GEMM_MIN_SIDE || m < GEMM_MIN_SIDE {
        // nalgebra's own loops: the transpose is copied, as `x.transpose() * x` does.
        return x.transpose() * x;
    }
    let xt = transposed(x);
    // Fewer than two blocks of at least BLOCK columns: one product.
    if m < 2 * BLOCK {
        return xt * x;
    }
    // The block columns: every one at least BLOCK wide (the last takes the remainder).
    let mut blocks = Vec::new();
    let mut start = 0;
    while start < m {
        let width = if m - start < 2 * BLOCK {
            m - start
        } else {
            BLOCK
        };
        blocks.push((start, width));
        start += width;
    }
    // Rows start.. of the block column start..start + width: the diagonal block and all below
    // it, (m − start) × width, both sides at least BLOCK ≥ GEMM_MIN_SIDE. The blocks are
    // independent products, computed in parallel on the caller's thread pool; each one's bits do
    // not depend on the thread that computes it.
    let products: Vec<DMatrix<f64>> = blocks
        .par_iter()
        .map(|&(start, width)| xt.rows(start, m - start) * x.columns(start, width))
        .collect();
    let mut out = DMatrix::zeros(m, m);
    for (&(start, width), block) in blocks.iter().zip(&products) {
        for b in 0..width {
            for a in 0..m - start {
                let v = block[(a, b)];
                out[(start + a, start + b)] = v;
                out[(start + b, start + a)] = v;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The blocked product is the plain product bit for bit: below the GEMM threshold, at one
    /// block, at two, with a remainder, and at the pendulum's value features (64 at Fourier order
    /// 3, 216 at order 5).
    #[test]
    fn gram_has_the_bits_of_the_plain_product() {
        for (n, m) in [
            (3, 2),
            (7, 5),
            (5, 40),
            (6, 6),
            (40, 9),
            (50, 31),
            (50, 32),
            (61, 47),
            (300, 64),
            (3000, 64),
            (700, 216),
            (2000, 90),
        ] {
            // Deterministic, irregular entries of mixed sign and scale.
            let x = DMatrix::from_fn(n, m, |i, j| {
                let t = (i * 31 + j * 17) as f64;
                (t * 0.37).sin() * (1.0 + (t * 0.011).cos() * 1e3)
            });
            let a = gram(&x);
            let b = x.transpose() * &x;
            assert_eq!(a.shape(), (m, m));
            let differ = a
                .iter()
                .zip(b.iter())
                .filter(|(u, v)| u.to_bits() != v.to_bits())
                .count();
            assert_eq!(differ, 0, "{n} × {m}: {differ} entries differ");
        }
    }
}
