//! The one dense kernel the network needs: `Y = X · Wᵀ (+ b)` for a layer whose `W` comes
//! `[out, in]` row-major (the PyTorch / candle layout). [`Dense::new`] packs `W` once, at
//! start-up, as `Wᵀ` (`[in, out]`, rows padded to a multiple of 8); the kernel then broadcasts
//! one input and multiplies it into 8 outputs at a time, register-tiled up to 4 rows × 16
//! outputs (one row × 64 for the single-row decoder layers), AVX2+FMA when the CPU has it
//! (checked once, at run time), and a scalar fallback that sums every output in the same
//! order (one fused multiply-add per input, then the bias), so both kernels give the same
//! bits. A layer can compute a range of its outputs only ([`Dense::apply_columns`]): the GMM
//! decoder needs the mode logits and one mode's means, not every mode's means and log-stds.
//! No allocation after [`Dense::new`]: every product goes into buffers sized at start-up
//! (the allocation proofs in `rt-tests/tests/allocation.rs` run inference).
//!
//! ```
//! use dgv_core::dgv::linalg::Dense;
//! let w = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0];          // 2 outputs × 3 inputs
//! let layer = Dense::new(&w, Some(&[0.5, -1.0]), 2, 3);
//! let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];          // 2 rows × 3
//! let mut y = [0.0; 4];
//! layer.apply(&x, 2, &mut y);
//! assert_eq!(y, [1.5, 4.0, 4.5, 10.0]);
//! let mut second = [0.0; 2];
//! layer.apply_columns(&x, 2, 1..2, &mut second);   // output 1 of both rows
//! assert_eq!(second, [4.0, 10.0]);
//! ```

use std::ops::Range;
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

/// Which kernel [`Dense`] uses on this CPU: `"avx2+fma"` or `"scalar"` (`DGV_NO_SIMD` forces
/// scalar).
pub fn kernel_name() -> &'static str {
    if use_avx2() {
        "avx2+fma"
    } else {
        "scalar"
    }
}

/// Lanes of one AVX2 vector; packed rows are padded to a multiple of it.
const LANES: usize = 8;

/// A dense layer `y[r][o] = Σ_i x[r][i] · w[o][i] + bias[o]`, its weights packed for the
/// kernel (see the module doc).
#[derive(Debug, Clone)]
pub struct Dense {
    inputs: usize,
    outputs: usize,
    /// Packed row length: `outputs` rounded up to [`LANES`].
    ld: usize,
    /// `Wᵀ`, `inputs` rows of `ld`, then one vector of slack so that a tile's last loads stay
    /// inside the buffer.
    packed: Vec<f32>,
    /// The bias padded to `ld + LANES`, or `None`.
    bias: Option<Vec<f32>>,
}

impl Dense {
    /// Packs `w` (`[outputs, inputs]` row-major) and `bias` (`[outputs]`).
    ///
    /// # Panics
    /// If `w` or `bias` is shorter than its shape.
    pub fn new(w: &[f32], bias: Option<&[f32]>, outputs: usize, inputs: usize) -> Self {
        assert!(w.len() >= outputs * inputs, "Dense: weight size");
        let ld = outputs.div_ceil(LANES) * LANES;
        let mut packed = vec![0.0; inputs * ld + LANES];
        for o in 0..outputs {
            for i in 0..inputs {
                packed[i * ld + o] = w[o * inputs + i];
            }
        }
        let bias = bias.map(|b| {
            assert!(b.len() >= outputs, "Dense: bias size");
            let mut padded = vec![0.0; ld + LANES];
            padded[..outputs].copy_from_slice(&b[..outputs]);
            padded
        });
        Self {
            inputs,
            outputs,
            ld,
            packed,
            bias,
        }
    }

    /// Inputs per row.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Outputs per row.
    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// `y` (`[rows, outputs]`) from `x` (`[rows, inputs]`); `y` is overwritten.
    pub fn apply(&self, x: &[f32], rows: usize, y: &mut [f32]) {
        self.apply_columns(x, rows, 0..self.outputs, y);
    }

    /// Outputs `columns` only: `y` is `[rows, columns.len()]`, row-major.
    pub fn apply_columns(&self, x: &[f32], rows: usize, columns: Range<usize>, y: &mut [f32]) {
        let width = columns.len();
        assert!(
            columns.end <= self.outputs && x.len() >= rows * self.inputs && y.len() >= rows * width,
            "Dense: buffer sizes"
        );
        if width == 0 || rows == 0 {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if use_avx2() {
            // SAFETY: the CPU supports AVX2 and FMA (checked above); the sizes are asserted
            // and `packed` / `bias` carry a vector of slack past every row a tile reads.
            unsafe { avx2::dense(self, x, rows, columns.start, width, y) };
            return;
        }
        self.scalar(x, rows, columns.start, width, y);
    }

    fn scalar(&self, x: &[f32], rows: usize, first: usize, width: usize, y: &mut [f32]) {
        for r in 0..rows {
            let xr = &x[r * self.inputs..(r + 1) * self.inputs];
            for c in 0..width {
                let column = first + c;
                let mut sum = 0.0f32;
                for (i, xi) in xr.iter().enumerate() {
                    sum = xi.mul_add(self.packed[i * self.ld + column], sum);
                }
                y[r * width + c] = sum + self.bias.as_ref().map_or(0.0, |b| b[column]);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Dense, LANES};
    use core::arch::x86_64::*;

    /// One block of a layer's outputs: the rows of `x` (`inputs` apart), the packed `Wᵀ`
    /// columns from `w` (rows `ld` apart), the bias from `bias`, written to `y` (rows
    /// `y_stride` apart), `valid` outputs of each row stored.
    #[derive(Clone, Copy)]
    struct Block {
        x: *const f32,
        inputs: usize,
        w: *const f32,
        ld: usize,
        bias: Option<*const f32>,
        y: *mut f32,
        y_stride: usize,
        valid: usize,
    }

    /// `R` rows × `V` vectors of outputs of `b` (of which `b.valid` are stored).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn tile<const R: usize, const V: usize>(b: Block) {
        let mut acc = [[_mm256_setzero_ps(); V]; R];
        for i in 0..b.inputs {
            let row = unsafe { b.w.add(i * b.ld) };
            let mut wv = [_mm256_setzero_ps(); V];
            for (v, wv) in wv.iter_mut().enumerate() {
                *wv = unsafe { _mm256_loadu_ps(row.add(v * LANES)) };
            }
            for (r, acc_row) in acc.iter_mut().enumerate() {
                let xb = _mm256_set1_ps(unsafe { *b.x.add(r * b.inputs + i) });
                for v in 0..V {
                    acc_row[v] = _mm256_fmadd_ps(xb, wv[v], acc_row[v]);
                }
            }
        }
        for (r, acc_row) in acc.iter().enumerate() {
            for (v, &sum) in acc_row.iter().enumerate() {
                let s = match b.bias {
                    Some(bias) => _mm256_add_ps(sum, unsafe { _mm256_loadu_ps(bias.add(v * LANES)) }),
                    None => sum,
                };
                let lanes = b.valid.saturating_sub(v * LANES).min(LANES);
                let out = unsafe { b.y.add(r * b.y_stride + v * LANES) };
                if lanes == LANES {
                    unsafe { _mm256_storeu_ps(out, s) };
                } else if lanes > 0 {
                    let mut t = [0.0f32; LANES];
                    unsafe { _mm256_storeu_ps(t.as_mut_ptr(), s) };
                    for (l, value) in t.iter().enumerate().take(lanes) {
                        unsafe { *out.add(l) = *value };
                    }
                }
            }
        }
    }

    /// Rows `rn` (1 … 4) of `b`, `V` vectors of outputs.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn rows_of<const V: usize>(rn: usize, b: Block) {
        unsafe {
            match rn {
                4 => tile::<4, V>(b),
                3 => tile::<3, V>(b),
                2 => tile::<2, V>(b),
                _ => tile::<1, V>(b),
            }
        }
    }

    /// Outputs `first .. first + width` of `rows` rows into `y` (`[rows, width]`).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn dense(layer: &Dense, x: &[f32], rows: usize, first: usize, width: usize, y: &mut [f32]) {
        let w0 = unsafe { layer.packed.as_ptr().add(first) };
        let b0 = layer.bias.as_ref().map(|b| unsafe { b.as_ptr().add(first) });
        let yp = y.as_mut_ptr();
        let mut r = 0;
        while r < rows {
            let rn = (rows - r).min(4);
            // The block of outputs `c ..` of rows `r ..`, `valid` of them stored per row.
            let block = |c: usize, valid: usize| Block {
                x: unsafe { x.as_ptr().add(r * layer.inputs) },
                inputs: layer.inputs,
                w: unsafe { w0.add(c) },
                ld: layer.ld,
                bias: b0.map(|b| unsafe { b.add(c) }),
                y: unsafe { yp.add(r * width + c) },
                y_stride: width,
                valid,
            };
            let mut c = 0;
            // A single row has no rows to share a weight load with: 8 independent sums
            // instead keep the FMA units busy.
            if rn == 1 {
                while width - c >= 8 * LANES {
                    unsafe { tile::<1, 8>(block(c, 8 * LANES)) };
                    c += 8 * LANES;
                }
            }
            while c < width {
                let valid = (width - c).min(2 * LANES);
                if valid > LANES {
                    unsafe { rows_of::<2>(rn, block(c, valid)) };
                } else {
                    unsafe { rows_of::<1>(rn, block(c, valid)) };
                }
                c += 2 * LANES;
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

    fn reference(x: &[f32], rows: usize, k: usize, w: &[f32], bias: &[f32], out: usize) -> Vec<f64> {
        let mut y = vec![0.0; rows * out];
        for r in 0..rows {
            for o in 0..out {
                y[r * out + o] = bias[o] as f64
                    + (0..k)
                        .map(|i| x[r * k + i] as f64 * w[o * k + i] as f64)
                        .sum::<f64>();
            }
        }
        y
    }

    fn random(n: usize, seed: &mut u32) -> Vec<f32> {
        (0..n)
            .map(|_| {
                *seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (*seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
            })
            .collect()
    }

    const SHAPES: [(usize, usize, usize); 9] = [
        (1, 1, 1),
        (3, 7, 5),
        (4, 8, 4),
        (5, 17, 9),
        (16, 64, 64),
        (13, 100, 33),
        (30, 32, 32),
        (1, 128, 645),
        (1, 112, 128),
    ];

    #[test]
    fn the_kernel_matches_a_double_precision_reference_and_the_scalar_kernel_bit_for_bit() {
        let mut seed = 1u32;
        for &(rows, k, out) in &SHAPES {
            let x = random(rows * k, &mut seed);
            let w = random(out * k, &mut seed);
            let b = random(out, &mut seed);
            let layer = Dense::new(&w, Some(&b), out, k);
            let want = reference(&x, rows, k, &w, &b, out);
            let mut fast = vec![0.0; rows * out];
            layer.apply(&x, rows, &mut fast);
            let mut scalar = vec![0.0; rows * out];
            layer.scalar(&x, rows, 0, out, &mut scalar);
            for i in 0..rows * out {
                assert!((fast[i] as f64 - want[i]).abs() < 1e-5, "{rows}x{k}x{out} [{i}]");
                assert_eq!(fast[i].to_bits(), scalar[i].to_bits(), "{rows}x{k}x{out} [{i}]");
            }
        }
    }

    #[test]
    fn a_range_of_outputs_is_those_outputs_of_the_whole_layer() {
        let mut seed = 7u32;
        for &(rows, k, out) in &SHAPES {
            let x = random(rows * k, &mut seed);
            let w = random(out * k, &mut seed);
            let layer = Dense::new(&w, None, out, k);
            let mut whole = vec![0.0; rows * out];
            layer.apply(&x, rows, &mut whole);
            for columns in [
                0..out,
                0..out.min(5),
                out / 3..out,
                out / 2..(out / 2 + 3).min(out),
            ] {
                let width = columns.len();
                let mut part = vec![f32::NAN; rows * width];
                layer.apply_columns(&x, rows, columns.clone(), &mut part);
                for r in 0..rows {
                    for (c, column) in columns.clone().enumerate() {
                        assert_eq!(part[r * width + c].to_bits(), whole[r * out + column].to_bits());
                    }
                }
            }
        }
    }
}
