//! Weight rounding of the quantiser: round to nearest, and error-feedback (GPTQ) rounding
//! over the calibration inputs' Gram matrix, with its Cholesky helpers.

pub(super) fn round_i8(v: f64) -> i8 {
    v.round().clamp(-127.0, 127.0) as i8
}

/// The rows of `w` (`out x dim`, row-major) rounded to nearest on the grids `q * step[o]`.
pub(super) fn round_nearest(w: &[f64], step: &[f64], dim: usize) -> Vec<i8> {
    w.chunks_exact(dim)
        .zip(step)
        .flat_map(|(row, &s)| row.iter().map(move |&f| round_i8(f / s)))
        .collect()
}

/// `X^T X / n` of the integer inputs `x` (n rows of `dim` activation values: codes less the
/// zero point, non-negative), row-major `dim x dim`.
pub(super) fn input_gram(x: &[Vec<i32>], dim: usize) -> Vec<f64> {
    let mut h = vec![0.0f64; dim * dim];
    for row in x {
        let v: Vec<f64> = row.iter().map(|&q| f64::from(q)).collect();
        for (i, &a) in v.iter().enumerate() {
            if a == 0.0 {
                continue;
            }
            for (hij, &c) in h[i * dim..(i + 1) * dim].iter_mut().zip(&v) {
                *hij += a * c;
            }
        }
    }
    let n = x.len().max(1) as f64;
    h.iter_mut().for_each(|v| *v /= n);
    h
}

/// Lower Cholesky factor of the symmetric positive definite `a` (`n x n`, row-major), or
/// `None` if a pivot is not positive.
pub(super) fn cholesky(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let dot: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            let v = a[i * n + j] - dot;
            if i == j {
                if !(v > 0.0 && v.is_finite()) {
                    return None;
                }
                l[i * n + i] = v.sqrt();
            } else {
                l[i * n + j] = v / l[j * n + j];
            }
        }
    }
    Some(l)
}

/// Inverse of the symmetric positive definite `a` from its lower Cholesky factor `l`.
pub(super) fn spd_inverse(l: &[f64], n: usize) -> Vec<f64> {
    // L^-1 by forward substitution, then A^-1 = L^-T L^-1.
    let mut li = vec![0.0f64; n * n];
    for c in 0..n {
        for i in c..n {
            let mut v = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                v -= l[i * n + k] * li[k * n + c];
            }
            li[i * n + c] = v / l[i * n + i];
        }
    }
    let mut inv = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..=i {
            let v: f64 = (i..n).map(|k| li[k * n + i] * li[k * n + j]).sum();
            inv[i * n + j] = v;
            inv[j * n + i] = v;
        }
    }
    inv
}

/// Error-feedback rounding of the rows of `w` (`out x dim`, row-major) onto the grids
/// `q * step[o]`, `q` in [-127, 127] (GPTQ, Frantar et al. 2023): the inputs are rounded
/// one at a time and each rounding error is spread over the inputs not yet rounded, in
/// proportion to how they co-vary on the calibration set (`h` = `X^T X / n` of the
/// layer's int8 inputs), which minimises the layer's output error `|(W - W_q) X|` far
/// better than rounding each weight to nearest. `damping` (times the mean diagonal) is
/// added to `h`'s diagonal; inputs never non-zero in calibration are rounded to nearest.
/// Falls back to rounding to nearest if `h` is numerically singular.
pub(super) fn gptq(w: &[f64], step: &[f64], h: &[f64], dim: usize, damping: f64) -> Vec<i8> {
    let nearest = || round_nearest(w, step, dim);
    let mut h = h.to_vec();
    let mean_diag = (0..dim).map(|i| h[i * dim + i]).sum::<f64>() / dim.max(1) as f64;
    if !(mean_diag > 0.0 && mean_diag.is_finite()) {
        return nearest();
    }
    for i in 0..dim {
        if h[i * dim + i] == 0.0 {
            h[i * dim + i] = mean_diag;
        }
        h[i * dim + i] += damping * mean_diag;
    }
    let Some(l) = cholesky(&h, dim) else {
        return nearest();
    };
    let hinv = spd_inverse(&l, dim);
    // Upper factor U of H^-1 = U^T U (the transpose of its lower Cholesky factor).
    let Some(lu) = cholesky(&hinv, dim) else {
        return nearest();
    };
    let mut out = Vec::with_capacity(w.len());
    let mut row = vec![0.0f64; dim];
    for (r, &s) in w.chunks_exact(dim).zip(step) {
        row.copy_from_slice(r);
        for i in 0..dim {
            let q = round_i8(row[i] / s);
            out.push(q);
            let d = lu[i * dim + i];
            let err = (row[i] - f64::from(q) * s) / d;
            for j in i + 1..dim {
                // U[i][j] = L[j][i].
                row[j] -= err * lu[j * dim + i];
            }
        }
    }
    out
}
