//! The one matrix product of the native learner, a checked wrapper over `gemm`.
//!
//! All matrices are dense row-major `f32` slices. `gemm` picks its kernel (AVX-512 / AVX2 /
//! scalar) at run time; for a given machine and shape the kernel and the summation order are
//! fixed, so results are bit-reproducible run to run.

/// `c[m][n] = (if accumulate { c } else { 0 }) + op(a) * op(b)`, where `op(a)` is `m x k` and
/// `op(b)` is `k x n`. With `a_t`, `a` is stored `[k][m]` (so `op(a) = a^T`); with `b_t`, `b` is
/// stored `[n][k]`.
///
/// # Panics
///
/// If a slice is shorter than its shape needs (a programming error in this module's callers).
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    m: usize,
    n: usize,
    k: usize,
    c: &mut [f32],
    accumulate: bool,
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
) {
    assert!(
        c.len() >= m * n && a.len() >= m * k && b.len() >= k * n,
        "matmul: slice too short"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    // (row stride, column stride) of each operand as stored.
    let (a_rs, a_cs) = if a_t {
        (1, m as isize)
    } else {
        (k as isize, 1)
    };
    let (b_rs, b_cs) = if b_t {
        (1, k as isize)
    } else {
        (n as isize, 1)
    };
    #[allow(unsafe_code)]
    // SAFETY: the assert above guarantees every element the strides address lies inside the
    // slices (a: max offset (m-1)*a_rs + (k-1)*a_cs < m*k, likewise b and c); `c` is borrowed
    // mutably and does not alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f32], a_t: bool, b: &[f32], b_t: bool) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0f64;
                for p in 0..k {
                    let av = if a_t { a[p * m + i] } else { a[i * k + p] };
                    let bv = if b_t { b[j * k + p] } else { b[p * n + j] };
                    s += av as f64 * bv as f64;
                }
                c[i * n + j] = s as f32;
            }
        }
        c
    }

    #[test]
    fn all_transpositions_match_the_definition() {
        let (m, n, k) = (5, 7, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        for a_t in [false, true] {
            for b_t in [false, true] {
                let want = naive(m, n, k, &a, a_t, &b, b_t);
                let mut c = vec![1.0; m * n];
                matmul(m, n, k, &mut c, false, &a, a_t, &b, b_t);
                for (x, y) in c.iter().zip(&want) {
                    assert!((x - y).abs() < 1e-5, "{a_t} {b_t}");
                }
                let mut c = vec![1.0; m * n];
                matmul(m, n, k, &mut c, true, &a, a_t, &b, b_t);
                for (x, y) in c.iter().zip(&want) {
                    assert!((x - 1.0 - y).abs() < 1e-5);
                }
            }
        }
    }
}
