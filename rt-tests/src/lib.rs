//! # dgv-rt-tests — the evidence for dgv's real-time claims
//!
//! [`CountingAllocator`] wraps the system allocator and counts the allocations made by the
//! *current thread* inside [`count_allocations`]. Install it as the global allocator of a
//! test binary:
//!
//! ```
//! use dgv_rt_tests::{count_allocations, CountingAllocator};
//!
//! #[global_allocator]
//! static ALLOCATOR: CountingAllocator = CountingAllocator;
//!
//! let (_, none) = count_allocations(|| [0u8; 64].iter().map(|&b| b as u64).sum::<u64>());
//! assert_eq!(none.allocations, 0);
//! let (_, some) = count_allocations(|| vec![1u8; 48]);
//! assert_eq!((some.allocations, some.bytes), (1, 48));
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

pub mod reference;
pub mod replay;

/// Allocations observed by [`count_allocations`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AllocationCount {
    /// Calls to `alloc`, `alloc_zeroed` and `realloc`.
    pub allocations: u64,
    /// Bytes requested by those calls.
    pub bytes: u64,
    /// Calls to `dealloc`.
    pub deallocations: u64,
}

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static BYTES: Cell<u64> = const { Cell::new(0) };
    static DEALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn note_allocation(size: usize) {
    // `try_with`: the allocator may run while thread-locals are being torn down.
    let _ = COUNTING.try_with(|counting| {
        if counting.get() {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
            BYTES.with(|b| b.set(b.get() + size as u64));
        }
    });
}

/// The system allocator, counting per thread while [`count_allocations`] runs.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to `System`; the bookkeeping touches only
// const-initialized thread-locals, which never allocate.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let _ = COUNTING.try_with(|counting| {
            if counting.get() {
                DEALLOCATIONS.with(|d| d.set(d.get() + 1));
            }
        });
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` and returns what it allocated on this thread. Only meaningful when
/// [`CountingAllocator`] is the global allocator.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, AllocationCount) {
    ALLOCATIONS.with(|a| a.set(0));
    BYTES.with(|b| b.set(0));
    DEALLOCATIONS.with(|d| d.set(0));
    COUNTING.with(|c| c.set(true));
    let result = f();
    COUNTING.with(|c| c.set(false));
    let count = AllocationCount {
        allocations: ALLOCATIONS.with(Cell::get),
        bytes: BYTES.with(Cell::get),
        deallocations: DEALLOCATIONS.with(Cell::get),
    };
    (result, count)
}

/// Percentiles of a set of durations (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LatencySummary {
    /// Samples.
    pub count: usize,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest sample.
    pub max_ns: u64,
}

impl LatencySummary {
    /// Summarizes `samples` (sorted in place). Empty input gives all zeros.
    pub fn of(samples: &mut [u64]) -> Self {
        samples.sort_unstable();
        let at = |q: f64| {
            if samples.is_empty() {
                0
            } else {
                samples[((samples.len() - 1) as f64 * q).round() as usize]
            }
        };
        Self {
            count: samples.len(),
            p50_ns: at(0.5),
            p99_ns: at(0.99),
            p999_ns: at(0.999),
            max_ns: samples.last().copied().unwrap_or(0),
        }
    }

    /// `{"count", "p50_us", "p99_us", "p999_us", "max_us"}`.
    pub fn to_json(&self) -> serde_json::Value {
        let us = |ns: u64| ns as f64 / 1e3;
        serde_json::json!({
            "count": self.count, "p50_us": us(self.p50_ns), "p99_us": us(self.p99_ns),
            "p999_us": us(self.p999_ns), "max_us": us(self.max_ns),
        })
    }

    /// `name  p50  p99  p99.9  max` in µs, one line.
    pub fn row(&self, name: &str) -> String {
        let us = |ns: u64| ns as f64 / 1e3;
        format!(
            "{name:<44} {:>9.3} {:>9.3} {:>9.3} {:>9.3}",
            us(self.p50_ns),
            us(self.p99_ns),
            us(self.p999_ns),
            us(self.max_ns)
        )
    }
}

/// Header matching [`LatencySummary::row`].
pub fn latency_header() -> String {
    format!(
        "{:<44} {:>9} {:>9} {:>9} {:>9}",
        "µs per call", "p50", "p99", "p99.9", "max"
    )
}

/// Writes random (untrained) model weights of `spec` to a temporary file, with the action
/// normalization std set to `action_std` (the scale of the increments), for tests and benches.
pub fn random_model_file(
    spec: dgv_core::dgv::model::ModelSpec,
    seed: u64,
    action_std: f32,
    name: &str,
) -> std::path::PathBuf {
    let mut weights = dgv_core::dgv::model::ModelWeights::random(spec, seed);
    weights.get_mut("norm.action.std").fill(action_std);
    let path = std::env::temp_dir().join(format!("dgv-{name}-{}.safetensors", std::process::id()));
    weights.save(&path).expect("write a model file to the temp dir");
    path
}

/// Writes a PNG histogram of latency samples (ns) of several series to `path`: 60 bins from 0
/// to the largest p99.9 of the series (later samples in the last bin), counts on a log axis.
pub fn histogram_png(path: &std::path::Path, title: &str, series: &[(&str, &[u64])]) -> std::io::Result<()> {
    use dgv_tools::plot::{Chart, Series};
    const BINS: usize = 60;
    let top_us = series
        .iter()
        .map(|(_, s)| {
            let mut v = s.to_vec();
            v.sort_unstable();
            v.get(((v.len() as f64 - 1.0) * 0.999).round() as usize)
                .copied()
                .unwrap_or(1) as f64
                / 1e3
        })
        .fold(1.0f64, f64::max);
    let width = top_us / BINS as f64;
    let mut chart = Chart::new(title, "latency us", "count").log_y(true);
    let bar = width / series.len() as f64;
    for (k, (name, samples)) in series.iter().enumerate() {
        let mut counts = [0u64; BINS];
        for &s in *samples {
            let bin = ((s as f64 / 1e3 / width) as usize).min(BINS - 1);
            counts[bin] += 1;
        }
        let points = counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &c)| (i as f64 * width + k as f64 * bar, c as f64))
            .collect();
        chart = chart.series(Series::bars(name, points, bar));
    }
    std::fs::write(path, chart.to_png(800, 420))
}

/// Where a bench writes `<name>.json` and `<name>.png`: `--out DIR`, else `results/rt/` in the
/// repository.
pub fn report_dir() -> std::path::PathBuf {
    let dir = std::env::args()
        .skip_while(|a| a != "--out")
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/rt"));
    std::fs::create_dir_all(&dir).expect("create the report directory");
    dir
}

/// Writes `json` to `<dir>/<name>.json` and the latency histogram of `series` to
/// `<dir>/<name>.png`, and says where.
pub fn write_report(
    dir: &std::path::Path,
    name: &str,
    title: &str,
    json: &serde_json::Value,
    series: &[(&str, &[u64])],
) {
    let json_path = dir.join(format!("{name}.json"));
    std::fs::write(&json_path, serde_json::to_string_pretty(json).unwrap()).expect("write the JSON report");
    let png_path = dir.join(format!("{name}.png"));
    histogram_png(&png_path, title, series).expect("write the PNG histogram");
    println!("wrote {} and {}", json_path.display(), png_path.display());
}

/// The `--model FILE` argument of a bench, made absolute (dgvd resolves relative paths in its
/// config against the config file's folder, which for a bench is a temporary one). Exits with
/// status 2 and the path named when the file does not exist.
pub fn model_path_arg() -> Option<String> {
    let model = std::env::args().skip_while(|a| a != "--model").nth(1)?;
    match std::fs::canonicalize(&model) {
        Ok(path) => Some(path.display().to_string()),
        Err(e) => {
            eprintln!("--model {model}: {e}");
            std::process::exit(2);
        }
    }
}
