//! The curvature blocks Φᵀ diag(c) Φ of the multinomial fit's negative Hessian (the module docs
//! of `glm`, `Derivatives`; `docs/algorithms.md#softmax-fit`), computed tile by tile from a
//! row-major copy of Φ without forming the T × d matrix c ∘ Φ or packing it.
//!
//! # Why the bits are the GEMM's
//! The general path multiplies Φᵀ by the columns c ∘ φ_b with nalgebra, which hands shapes above
//! its small-matrix threshold to `matrixmultiply`. On a CPU with AVX2 and FMA (and no AVX-512,
//! for which the crate has another kernel), that crate's kernel computes every entry as a chain of
//! fused multiply–adds over the samples, restarted from zero every [`KC`] samples, and adds each
//! chain to the entry, the first to +0 (one rounding each). This kernel does the same per entry,
//! with the same products c_t φ_tb rounded once, so the two give the same bits; `tests` compares
//! them at many shapes. Elsewhere (another CPU, or a shape that nalgebra multiplies by its own
//! loop) [`applies`] is false and the caller keeps the general path.
//!
//! Only the entries a ≤ b of a diagonal block are written when `upper` is set (its tiles skip most
//! of the rest): the caller fills those blocks from their upper triangle.

/// The sample chunk of `matrixmultiply`'s f64 kernels (its `D_KC`, 256 unless the crate was built
/// with `MATMUL_DGEMM_KC` set): every entry's chain of multiply–adds restarts at this boundary.
const KC: usize = 256;

/// nalgebra multiplies by `matrixmultiply` only when all four dimensions exceed this.
const SMALL_DIM: usize = 5;

/// Feature rows of a tile (one broadcast each).
const TILE_ROWS: usize = 4;
/// At most this many vectors of four columns per tile (4 × 2 accumulators).
const TILE_VECTORS: usize = 2;

/// Φ (T × d) stored by rows, each padded with zeros to a multiple of four columns.
pub(super) struct Rows {
    data: Vec<f64>,
    width: usize,
    d: usize,
    n: usize,
}

impl Rows {
    /// The row-major, padded copy of the column-major `phi` (`d` columns of `n` samples).
    /// `buffer(len)` gives the empty buffer the rows are written into.
    pub(super) fn new(
        phi: &[f64],
        n: usize,
        d: usize,
        buffer: impl FnOnce(usize) -> Vec<f64>,
    ) -> Self {
        let width = d.div_ceil(4) * 4;
        let mut data = buffer(n * width);
        for t in 0..n {
            data.extend((0..d).map(|j| phi[j * n + t]));
            data.extend(std::iter::repeat_n(0.0, width - d));
        }
        Rows { data, width, d, n }
    }

    /// The rows' storage, leaving no rows.
    pub(super) fn take(&mut self) -> Vec<f64> {
        self.n = 0;
        std::mem::take(&mut self.data)
    }
}

/// True when [`weighted_grams`] runs and gives the bits of nalgebra's product for `n` samples
/// and `d` features: x86_64 with AVX2 and FMA but without AVX-512 (so that `matrixmultiply` runs
/// its AVX2 FMA kernel) and d, n above nalgebra's small-matrix threshold. On an AVX-512 CPU the
/// crate's AVX-512 kernel keeps a chunk sum of −0 where the AVX2 one gives +0, so the general path
/// stays there.
pub(super) fn applies(n: usize, d: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        n > SMALL_DIM
            && d > SMALL_DIM
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && !std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (n, d);
        false
    }
}

/// For each block q: out_q[a + d · b] = Σ_t φ_ta (c_qt φ_tb) for a, b < d (only a ≤ b when
/// `upper[q]`), each entry summed as `matrixmultiply`'s FMA kernel sums it (the module docs).
/// `c` holds the blocks' weights one block after the other (n each) and `out` the d × d blocks
/// (column-major) side by side. Does nothing unless [`applies`]`(n, d)`.
pub(super) fn weighted_grams(rows: &Rows, c: &[f64], upper: &[bool], out: &mut [f64]) {
    let (n, d) = (rows.n, rows.d);
    assert!(c.len() == upper.len() * n && out.len() == upper.len() * d * d);
    #[cfg(target_arch = "x86_64")]
    if applies(n, d) {
        // SAFETY: `applies` checked that the CPU has AVX2 and FMA.
        #[allow(unsafe_code)]
        unsafe {
            avx2::grams(rows, c, upper, out)
        };
    }
}

/// One tile of a block: rows a0..a0 + 4 (padding included) by the column vectors v0..v0 + nv.
#[derive(Clone, Copy)]
struct Tile {
    block: usize,
    a0: usize,
    v0: usize,
    nv: usize,
}

/// The tiles of every block, in block order. A diagonal block starts each row group at the
/// vector holding its first row (the columns b ≥ a), but at least two vectors before the last,
/// so that the group's tiles have eight independent chains where they can (to hide the latency
/// of the multiply–adds).
fn plan(d: usize, vectors: usize, upper: &[bool]) -> Vec<Tile> {
    let mut tiles = Vec::new();
    for (block, upper) in upper.iter().enumerate() {
        for a0 in (0..d).step_by(TILE_ROWS) {
            let mut v0 = if *upper {
                (a0 / 4).min(vectors.saturating_sub(2))
            } else {
                0
            };
            while v0 < vectors {
                let left = vectors - v0;
                let nv = left.min(TILE_VECTORS);
                tiles.push(Tile { block, a0, v0, nv });
                v0 += nv;
            }
        }
    }
    tiles
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2 {
    use super::{KC, Rows, TILE_ROWS, TILE_VECTORS, Tile, plan};
    use std::arch::x86_64::*;

    type Values = [[[f64; 4]; TILE_VECTORS]; TILE_ROWS];

    /// [`super::weighted_grams`] on a CPU with AVX2 and FMA. The samples are taken a chunk of
    /// [`KC`] at a time (the chunk's rows and weighted rows stay in cache for all its tiles);
    /// each tile sums the chunk from zero and adds the sum to its total.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn grams(rows: &Rows, c: &[f64], upper: &[bool], out: &mut [f64]) {
        let (n, d, width) = (rows.n, rows.d, rows.width);
        let tiles = plan(d, width / 4, upper);
        let mut totals: Vec<Values> = vec![[[[0.0; 4]; TILE_VECTORS]; TILE_ROWS]; tiles.len()];
        let mut start = 0;
        while start < n {
            let end = (start + KC).min(n);
            let chunk = &rows.data[start * width..end * width];
            for (tile, total) in tiles.iter().zip(totals.iter_mut()) {
                let weights = &c[tile.block * n + start..tile.block * n + end];
                let sums = match tile.nv {
                    2 => chunk_sums::<2>(chunk, weights, width, *tile),
                    _ => chunk_sums::<1>(chunk, weights, width, *tile),
                };
                for (total, sums) in total.iter_mut().zip(&sums) {
                    for (total, sums) in total.iter_mut().zip(sums) {
                        for (total, sum) in total.iter_mut().zip(sums) {
                            *total += *sum;
                        }
                    }
                }
            }
            start = end;
        }
        for (tile, values) in tiles.iter().zip(&totals) {
            let block = &mut out[tile.block * d * d..(tile.block + 1) * d * d];
            for (i, row) in values.iter().enumerate() {
                let a = tile.a0 + i;
                if a >= d {
                    break;
                }
                for (v, lanes) in row.iter().take(tile.nv).enumerate() {
                    for (l, value) in lanes.iter().enumerate() {
                        let b = 4 * (tile.v0 + v) + l;
                        if b < d && (!upper[tile.block] || a <= b) {
                            block[a + d * b] = *value;
                        }
                    }
                }
            }
        }
    }

    /// One tile's sums over one chunk: Σ_t φ_t,a0+i · y_t,4(v0+v)+l, a chain of multiply–adds
    /// in the order of t from zero.
    #[target_feature(enable = "avx2,fma")]
    fn chunk_sums<const NV: usize>(
        chunk: &[f64],
        weights: &[f64],
        width: usize,
        tile: Tile,
    ) -> Values {
        let mut acc = [[_mm256_setzero_pd(); NV]; TILE_ROWS];
        let columns = 4 * tile.v0..4 * (tile.v0 + NV);
        for (row, ct) in chunk.chunks_exact(width).zip(weights) {
            // y_t = c_t φ_t, rounded once per entry as the general path's columns are.
            let ct = _mm256_set1_pd(*ct);
            let mut yv = [_mm256_setzero_pd(); NV];
            for (yv, four) in yv.iter_mut().zip(row[columns.clone()].chunks_exact(4)) {
                // SAFETY: `four` holds four f64 (an unaligned load is allowed).
                *yv = _mm256_mul_pd(ct, unsafe { _mm256_loadu_pd(four.as_ptr()) });
            }
            for (acc, x) in acc.iter_mut().zip(&row[tile.a0..tile.a0 + TILE_ROWS]) {
                let x = _mm256_set1_pd(*x);
                for (acc, yv) in acc.iter_mut().zip(&yv) {
                    *acc = _mm256_fmadd_pd(x, *yv, *acc);
                }
            }
        }
        let mut values = [[[0.0; 4]; TILE_VECTORS]; TILE_ROWS];
        for (values, acc) in values.iter_mut().zip(&acc) {
            for (value, acc) in values.iter_mut().zip(acc) {
                // SAFETY: `value` holds four f64 (an unaligned store is allowed).
                unsafe { _mm256_storeu_pd(value.as_mut_ptr(), *acc) };
            }
        }
        values
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// The general path's product: Φᵀ times the columns c ∘ φ_b (nalgebra's gemm).
    fn by_gemm(phi: &DMatrix<f64>, c: &[f64]) -> DMatrix<f64> {
        let (n, d) = phi.shape();
        let columns = DMatrix::from_fn(n, d, |t, b| c[t] * phi[(t, b)]);
        let mut product = DMatrix::zeros(d, d);
        product.gemm(1.0, &phi.transpose(), &columns, 0.0);
        product
    }

    #[test]
    fn the_tiles_give_the_bits_of_the_gemm_at_every_shape() {
        // A small xorshift generator: uniform values in [−1, 1).
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let mut checked = 0;
        let shapes = [
            (6, 6),
            (7, 10),
            (255, 11),
            (256, 10),
            (257, 13),
            (513, 16),
            (1000, 17),
            (5000, 10),
            (300, 25),
            (40, 32),
        ];
        for &(n, d) in &shapes {
            if !applies(n, d) {
                continue;
            }
            let phi = DMatrix::from_fn(n, d, |_, _| 2.0 * uniform());
            let rows = Rows::new(phi.as_slice(), n, d, Vec::with_capacity);
            // Three blocks as a fit with three free classes has them: diagonal, off-diagonal, ….
            let upper = [true, false, true];
            let c: Vec<f64> = (0..3 * n).map(|_| 0.3 * uniform()).collect();
            let mut out = vec![f64::NAN; 3 * d * d];
            weighted_grams(&rows, &c, &upper, &mut out);
            for (q, upper) in upper.iter().enumerate() {
                let want = by_gemm(&phi, &c[q * n..(q + 1) * n]);
                for b in 0..d {
                    for a in 0..d {
                        let got = out[q * d * d + a + d * b];
                        if *upper && a > b {
                            assert!(got.is_nan(), "({a}, {b}) below the diagonal was written");
                        } else {
                            assert_eq!(
                                got.to_bits(),
                                want[(a, b)].to_bits(),
                                "n {n}, d {d}, block {q}, ({a}, {b})"
                            );
                        }
                    }
                }
            }
            checked += 1;
        }
        // On a CPU without AVX2 and FMA nothing applies, and the general path is the only one.
        if applies(10, 10) {
            assert_eq!(checked, shapes.len());
        }
    }

    #[test]
    fn every_needed_entry_has_one_tile_and_diagonal_row_groups_start_with_two_vectors() {
        for d in 1usize..40 {
            let vectors = d.div_ceil(4);
            let tiles = plan(d, vectors, &[true, false]);
            for (block, upper) in [true, false].iter().enumerate() {
                for a in 0..d {
                    for b in 0..d {
                        if *upper && a > b {
                            continue;
                        }
                        let covered = tiles.iter().filter(|t| {
                            t.block == block
                                && (t.a0..t.a0 + TILE_ROWS).contains(&a)
                                && (4 * t.v0..4 * (t.v0 + t.nv)).contains(&b)
                        });
                        assert_eq!(covered.count(), 1, "d {d}, block {block}, ({a}, {b})");
                    }
                }
            }
            for (i, t) in tiles.iter().enumerate() {
                assert!(t.nv >= 1 && t.nv <= TILE_VECTORS && t.v0 + t.nv <= vectors);
                let starts_group =
                    i == 0 || tiles[i - 1].a0 != t.a0 || tiles[i - 1].block != t.block;
                if t.block == 0 && starts_group && vectors >= 2 {
                    assert_eq!(t.nv, 2, "d {d}: {:?}", (t.a0, t.v0, t.nv));
                }
            }
        }
    }

    #[test]
    fn small_shapes_are_left_to_the_general_path() {
        assert!(!applies(5, 10));
        assert!(!applies(100, 5));
    }
}
