//! Temporal ensembling of overlapping action chunks (as in ACT, Zhao et al. 2023).
//!
//! The network proposes H steps every cycle but the pipeline replans every cycle, so the
//! chunk of `a` cycles ago also proposed an increment for the period that starts now (its step
//! `a`), and for the ones after it. [`ChunkEnsemble::blend`] keeps the last K chunks and gives
//! step k of the plan the weighted mean of every kept chunk's proposal for that same period,
//! with weight `exp(−decay · a)` for a chunk `a` cycles old. Gripper commands are blended the
//! same way. With K = 1 the newest chunk passes unchanged.
//!
//! A chunk counts only if it was proposed exactly `a` cycles ago (the cycle numbers are
//! stored): after a hold, a skipped cycle or a [`reset`](ChunkEnsemble::reset), the older
//! proposals drop out rather than being shifted onto the wrong periods.
//!
//! ```
//! use dgv_core::dgv::ensemble::ChunkEnsemble;
//! // Chunks of 2 steps × 1 value, the last 2 chunks, equal weights.
//! let mut ensemble = ChunkEnsemble::new(2, 1, 2, 0.0);
//! assert_eq!(ensemble.blend(1, &[1.0, 3.0]), &[1.0, 3.0]);
//! // Cycle 2: the period now was step 1 of cycle 1's chunk (3.0) and is step 0 of this one.
//! assert_eq!(ensemble.blend(2, &[5.0, 7.0]), &[4.0, 7.0]);
//! ```

/// The last K chunks and the blended plan, sized at start-up.
#[derive(Debug, Clone)]
pub struct ChunkEnsemble {
    horizon: usize,
    dims: usize,
    /// `[K × H × dims]`, slot `cycle % K`.
    chunks: Vec<f32>,
    /// The cycle each slot's chunk was proposed in (`None`: empty).
    proposed_in: Vec<Option<u64>>,
    /// `exp(−decay · a)` for `a = 0..K`.
    weights: Vec<f32>,
    blended: Vec<f32>,
}

impl ChunkEnsemble {
    /// An ensemble of the last `chunks` chunks of `horizon` steps × `dims` values, weighting a
    /// chunk `a` cycles old by `exp(−decay · a)`. `chunks` is clamped into `1..=horizon` (an
    /// older chunk proposes nothing for the period now).
    pub fn new(horizon: usize, dims: usize, chunks: usize, decay: f64) -> Self {
        let kept = chunks.clamp(1, horizon.max(1));
        Self {
            horizon,
            dims,
            chunks: vec![0.0; kept * horizon * dims],
            proposed_in: vec![None; kept],
            weights: (0..kept).map(|a| (-decay * a as f64).exp() as f32).collect(),
            blended: vec![0.0; horizon * dims],
        }
    }

    /// Chunks kept (K).
    pub fn kept(&self) -> usize {
        self.proposed_in.len()
    }

    /// Forgets every chunk (a new task).
    pub fn reset(&mut self) {
        self.proposed_in.fill(None);
    }

    /// Stores `chunk` (`[H × dims]`), proposed in cycle `cycle`, and returns the blended plan
    /// for the periods from this cycle on (`[H × dims]`).
    pub fn blend(&mut self, cycle: u64, chunk: &[f32]) -> &[f32] {
        let (h, d, k) = (self.horizon, self.dims, self.kept());
        let len = h * d;
        assert_eq!(chunk.len(), len, "a chunk is H × dims values");
        let slot = (cycle % k as u64) as usize;
        self.chunks[slot * len..(slot + 1) * len].copy_from_slice(chunk);
        self.proposed_in[slot] = Some(cycle);
        for step in 0..h {
            let out = &mut self.blended[step * d..(step + 1) * d];
            out.fill(0.0);
            let mut total = 0.0f32;
            for age in 0..k.min(h - step) {
                let Some(then) = cycle.checked_sub(age as u64) else {
                    break;
                };
                let s = (then % k as u64) as usize;
                if self.proposed_in[s] != Some(then) {
                    continue;
                }
                let w = self.weights[age];
                let proposed = &self.chunks[s * len + (step + age) * d..s * len + (step + age + 1) * d];
                for (o, p) in out.iter_mut().zip(proposed) {
                    *o += w * p;
                }
                total += w;
            }
            for o in out.iter_mut() {
                *o /= total;
            }
        }
        &self.blended
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_kept_chunk_passes_the_newest_unchanged() {
        let mut e = ChunkEnsemble::new(3, 2, 1, 0.5);
        e.blend(1, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(
            e.blend(2, &[7.0, 8.0, 9.0, 10.0, 11.0, 12.0]),
            &[7.0, 8.0, 9.0, 10.0, 11.0, 12.0]
        );
    }

    #[test]
    fn each_period_is_the_weighted_mean_of_what_every_kept_chunk_proposed_for_it() {
        let decay = 1.0f64;
        let mut e = ChunkEnsemble::new(3, 1, 3, decay);
        e.blend(10, &[1.0, 2.0, 3.0]);
        e.blend(11, &[4.0, 5.0, 6.0]);
        let out = e.blend(12, &[7.0, 8.0, 9.0]).to_vec();
        let w1 = (-decay).exp() as f32;
        let w2 = (-2.0 * decay).exp() as f32;
        // Period 12: step 0 of cycle 12, step 1 of cycle 11, step 2 of cycle 10.
        let p12 = (7.0 + w1 * 5.0 + w2 * 3.0) / (1.0 + w1 + w2);
        // Period 13: step 1 of cycle 12, step 2 of cycle 11 (cycle 10 proposed nothing for it).
        let p13 = (8.0 + w1 * 6.0) / (1.0 + w1);
        for (got, want) in out.iter().zip([p12, p13, 9.0]) {
            assert!((got - want).abs() < 1e-6, "{out:?}");
        }
    }

    #[test]
    fn a_chunk_from_a_skipped_cycle_or_before_a_reset_is_not_shifted_onto_the_wrong_period() {
        let mut e = ChunkEnsemble::new(2, 1, 2, 0.0);
        e.blend(1, &[1.0, 3.0]);
        // Cycle 2 planned nothing (a hold): cycle 1's chunk is 2 cycles old by cycle 3.
        assert_eq!(e.blend(3, &[5.0, 7.0]), &[5.0, 7.0]);
        e.reset();
        assert_eq!(e.blend(4, &[9.0, 11.0]), &[9.0, 11.0]);
    }
}
