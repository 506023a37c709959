//! The one dense kernel the network needs: `Y = X · Wᵀ (+ b)`, with `W` stored `[out, in]`
//! row-major (the PyTorch / candle layout), register-tiled 4 rows × 4 outputs, AVX2+FMA when
//! the CPU has it (checked once, at run time) and a scalar fallback with the same summation
//! order per lane group. No allocation (DESIGN.md: every library sgemm tried allocates per
//! call).
//!
//! ```
//! use dgv_daemon::dgv::linalg::linear;
//! let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];          // 2 rows × 3
//! let w = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0];          // 2 outputs × 3
//! let mut y = [0.0; 4];
//! linear(&x, 2, 3, &w, Some(&[0.5, -1.0]), 2, &mut y);
//! assert_eq!(y, [1.5, 4.0, 4.5, 10.0]);
//! ```

use std::sync::OnceLock;

fn use_avx2() -> bool {
    static AVX2: OnceLock<bool> = OnceLock::new();
    *AVX2.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            std::env::var_os("DGV_NO_SIMD").is_none()
                && is_x86_feature_detected!("avx2")
                && is_x86_feature_detected!("fma")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// Which kernel [`linear`] uses on this CPU: `"avx2+fma"` or `"scalar"` (`DGV_NO_SIMD` forces
/// scalar).
pub fn kernel_name() -> &'static str {
    if use_avx2() {
        "avx2+fma"
    } else {
        "scalar"
    }
}

/// `y[r][o] = Σ_k x[r][k] · w[o][k] + bias[o]` for `rows` rows of `k` inputs and `out` outputs.
/// `y` is overwritten.
pub fn linear(x: &[f32], rows: usize, k: usize, w: &[f32], bias: Option<&[f32]>, out: usize, y: &mut [f32]) {
    assert!(
        x.len() >= rows * k && w.len() >= out * k && y.len() >= rows * out,
        "linear: buffer sizes"
    );
    if let Some(b) = bias {
        assert!(b.len() >= out, "linear: bias size");
    }
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above); bounds are asserted.
        unsafe { avx2::linear(x, rows, k, w, bias, out, y) };
        return;
    }
    scalar_linear(x, rows, k, w, bias, out, y);
}

/// Dot product in 8 interleaved partial sums, combined in a fixed order — the same order as
/// the AVX2 lanes, so both kernels agree closely.
fn dot_scalar(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let chunks = a.len() / 8;
    for c in 0..chunks {
        for l in 0..8 {
            acc[l] = a[c * 8 + l].mul_add(b[c * 8 + l], acc[l]);
        }
    }
    let mut sum = ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]));
    for i in chunks * 8..a.len() {
        sum = a[i].mul_add(b[i], sum);
    }
    sum
}

fn scalar_linear(
    x: &[f32],
    rows: usize,
    k: usize,
    w: &[f32],
    bias: Option<&[f32]>,
    out: usize,
    y: &mut [f32],
) {
    for r in 0..rows {
        let xr = &x[r * k..(r + 1) * k];
        for o in 0..out {
            let b = bias.map_or(0.0, |b| b[o]);
            y[r * out + o] = dot_scalar(xr, &w[o * k..(o + 1) * k]) + b;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use core::arch::x86_64::*;

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn hsum(v: __m256) -> f32 {
        // Lanes (0+4), (1+5), (2+6), (3+7), then pairwise: the scalar kernel's order.
        let lo = _mm256_castps256_ps128(v);
        let hi = _mm256_extractf128_ps(v, 1);
        let s = _mm_add_ps(lo, hi); // [0+4, 1+5, 2+6, 3+7]
        let shuf = _mm_movehl_ps(s, s); // [2+6, 3+7, ..]
        let t = _mm_add_ps(s, shuf); // [(0+4)+(2+6), (1+5)+(3+7), ..]
        let u = _mm_shuffle_ps(t, t, 0b01);
        _mm_cvtss_f32(_mm_add_ss(t, u))
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn tail(x: &[f32], w: &[f32], from: usize, mut sum: f32) -> f32 {
        for i in from..x.len() {
            sum = x[i].mul_add(w[i], sum);
        }
        sum
    }

    /// 4×4 register tile of dot products over k in steps of 8.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn linear(
        x: &[f32],
        rows: usize,
        k: usize,
        w: &[f32],
        bias: Option<&[f32]>,
        out: usize,
        y: &mut [f32],
    ) {
        let k8 = k / 8 * 8;
        let xp = x.as_ptr();
        let wp = w.as_ptr();
        let mut r = 0;
        while r < rows {
            let rn = (rows - r).min(4);
            let mut o = 0;
            while o < out {
                let on = (out - o).min(4);
                let mut acc = [[_mm256_setzero_ps(); 4]; 4];
                let mut kk = 0;
                while kk < k8 {
                    let mut wv = [_mm256_setzero_ps(); 4];
                    for (j, wv) in wv.iter_mut().enumerate().take(on) {
                        *wv = unsafe { _mm256_loadu_ps(wp.add((o + j) * k + kk)) };
                    }
                    for (i, acc_row) in acc.iter_mut().enumerate().take(rn) {
                        let xv = unsafe { _mm256_loadu_ps(xp.add((r + i) * k + kk)) };
                        for j in 0..on {
                            acc_row[j] = _mm256_fmadd_ps(xv, wv[j], acc_row[j]);
                        }
                    }
                    kk += 8;
                }
                for (i, acc_row) in acc.iter().enumerate().take(rn) {
                    let xr = &x[(r + i) * k..(r + i + 1) * k];
                    for j in 0..on {
                        let wr = &w[(o + j) * k..(o + j + 1) * k];
                        let sum = unsafe { tail(xr, wr, k8, hsum(acc_row[j])) };
                        y[(r + i) * out + o + j] = sum + bias.map_or(0.0, |b| b[o + j]);
                    }
                }
                o += 4;
            }
            r += 4;
        }
    }
}

/// `y += x` elementwise.
pub fn add_assign(y: &mut [f32], x: &[f32]) {
    for (a, b) in y.iter_mut().zip(x) {
        *a += b;
    }
}

/// ReLU in place.
pub fn relu(y: &mut [f32]) {
    for v in y {
        *v = v.max(0.0);
    }
}

/// Numerically stable softmax in place.
pub fn softmax(v: &mut [f32]) {
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for x in v.iter_mut() {
        *x = (*x - max).exp();
        sum += *x;
    }
    for x in v.iter_mut() {
        *x /= sum;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(x: &[f32], rows: usize, k: usize, w: &[f32], out: usize) -> Vec<f64> {
        let mut y = vec![0.0; rows * out];
        for r in 0..rows {
            for o in 0..out {
                y[r * out + o] = (0..k).map(|i| x[r * k + i] as f64 * w[o * k + i] as f64).sum();
            }
        }
        y
    }

    #[test]
    fn both_kernels_match_a_double_precision_reference_on_ragged_shapes() {
        let mut seed = 1u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        for &(rows, k, out) in &[
            (1, 1, 1),
            (3, 7, 5),
            (4, 8, 4),
            (5, 17, 9),
            (16, 64, 64),
            (13, 100, 33),
        ] {
            let x: Vec<f32> = (0..rows * k).map(|_| next()).collect();
            let w: Vec<f32> = (0..out * k).map(|_| next()).collect();
            let want = reference(&x, rows, k, &w, out);
            let mut simd = vec![0.0; rows * out];
            linear(&x, rows, k, &w, None, out, &mut simd);
            let mut scalar = vec![0.0; rows * out];
            scalar_linear(&x, rows, k, &w, None, out, &mut scalar);
            for i in 0..rows * out {
                assert!(
                    (simd[i] as f64 - want[i]).abs() < 1e-5,
                    "simd {rows}x{k}x{out} [{i}]"
                );
                assert!(
                    (scalar[i] as f64 - want[i]).abs() < 1e-5,
                    "scalar {rows}x{k}x{out} [{i}]"
                );
                assert!(
                    (simd[i] - scalar[i]).abs() <= 1e-6 * (1.0 + scalar[i].abs()),
                    "kernels agree"
                );
            }
        }
    }
}
