//! [`product`] written with AVX2 intrinsics: the same fused multiply-adds in the same order
//! (`_mm256_fmadd_ps(x, b, c)` is `x.mul_add(b, c)` on 8 lanes), with each step's columns of
//! `b` loaded once into registers. Left to itself the compiler folds those loads into every
//! multiply-add instead — 18 loads per 12 multiply-adds, which made the loop load-bound on an
//! AMD EPYC. The last `n % 16` columns (a network's 1 or 2 outputs) run as blocks of 8
//! columns over zero-padded copies: lanes past `n` compute unused sums, and the used ones
//! get the same operations as every other element.

use super::{L, Product};
use std::arch::x86_64::*;

/// # Safety
/// The CPU has AVX2 and FMA; `a`, `b`, `c` hold `m × k`, `k × n`, `m × n` elements and
/// `(a_row, a_k)` is `(k, 1)` or `(1, m)`.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn product(p: &Product, c: &mut [f32]) {
    let Product { b, m, k, n, .. } = *p;
    let full = n - n % L;
    // SAFETY: as the caller promises.
    unsafe { full_columns::<6>(p, c) };
    if full == n {
        return;
    }
    // The last columns, padded to 8 or 16.
    let w = n - full;
    let cols = if w <= 8 { 8 } else { 16 };
    let mut bp = vec![0.0f32; k * cols];
    for kk in 0..k {
        bp[kk * cols..kk * cols + w].copy_from_slice(&b[kk * n + full..kk * n + n]);
    }
    let padded = Product {
        b: &bp,
        n: cols,
        ..*p
    };
    let mut cp = vec![0.0f32; m * cols];
    for i in 0..m {
        cp[i * cols..i * cols + w].copy_from_slice(&c[i * n + full..i * n + n]);
    }
    // SAFETY: the padded copies hold `k × cols` and `m × cols` elements.
    unsafe {
        if cols == 8 {
            rows::<12, 1>(&padded, &mut cp, 0);
        } else {
            rows::<6, 2>(&padded, &mut cp, 0);
        }
    }
    for i in 0..m {
        c[i * n + full..i * n + n].copy_from_slice(&cp[i * cols..i * cols + w]);
    }
}

/// Blocks of `R` rows × [`L`] columns over the first `n - n % L` columns, then single
/// rows.
///
/// # Safety
/// As [`product`].
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn full_columns<const R: usize>(p: &Product, c: &mut [f32]) {
    let n = p.n;
    for j in (0..n - n % L).step_by(L) {
        // SAFETY: as the caller promises.
        unsafe { rows::<R, 2>(p, c, j) };
    }
}

/// Every row of the `8 V` columns from `j`: `R` rows at a time, then single rows.
///
/// # Safety
/// As [`product`], with columns `j..j + 8 V` inside `n`.
#[target_feature(enable = "avx2,fma")]
unsafe fn rows<const R: usize, const V: usize>(p: &Product, c: &mut [f32], j: usize) {
    let m = p.m;
    let mut i = 0;
    while i + R <= m {
        // SAFETY: as the caller promises, rows i..i + R exist.
        unsafe { block::<R, V>(p, c, i, j) };
        i += R;
    }
    // The last rows as one block, not one by one: a single row's two multiply-add chains
    // wait on their own latency (64 = 10 × 6 + 4 rows of a layer's weights).
    while m - i >= 6 {
        // SAFETY: as above, rows i..i + 6 exist.
        unsafe { block::<6, V>(p, c, i, j) };
        i += 6;
    }
    // SAFETY: as above, rows i..m exist.
    unsafe {
        match m - i {
            0 => {}
            1 => block::<1, V>(p, c, i, j),
            2 => block::<2, V>(p, c, i, j),
            3 => block::<3, V>(p, c, i, j),
            4 => block::<4, V>(p, c, i, j),
            _ => block::<5, V>(p, c, i, j),
        }
    }
}

/// `R` rows × `8 V` columns of `c` from row `i`, column `j`, in registers over the whole
/// `k` loop.
///
/// # Safety
/// As [`rows`], with rows `i..i + R` inside `m`.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn block<const R: usize, const V: usize>(p: &Product, c: &mut [f32], i: usize, j: usize) {
    let Product {
        a,
        a_row,
        a_k,
        b,
        k,
        n,
        ..
    } = *p;
    let (a, b, c) = (a.as_ptr(), b.as_ptr(), c.as_mut_ptr());
    // SAFETY (whole body): every offset is below the lengths the caller promises.
    unsafe {
        let mut acc = [[_mm256_setzero_ps(); V]; R];
        for (r, row) in acc.iter_mut().enumerate() {
            let p = c.add((i + r) * n + j);
            for (v, x) in row.iter_mut().enumerate() {
                *x = _mm256_loadu_ps(p.add(8 * v));
            }
        }
        for kk in 0..k {
            let bp = b.add(kk * n + j);
            let mut bv = [_mm256_setzero_ps(); V];
            for (v, x) in bv.iter_mut().enumerate() {
                *x = _mm256_loadu_ps(bp.add(8 * v));
            }
            let ap = a.add(i * a_row + kk * a_k);
            for (r, row) in acc.iter_mut().enumerate() {
                let x = _mm256_broadcast_ss(&*ap.add(r * a_row));
                for (acc, &bv) in row.iter_mut().zip(&bv) {
                    *acc = _mm256_fmadd_ps(x, bv, *acc);
                }
            }
        }
        for (r, row) in acc.iter().enumerate() {
            let p = c.add((i + r) * n + j);
            for (v, x) in row.iter().enumerate() {
                _mm256_storeu_ps(p.add(8 * v), *x);
            }
        }
    }
}
