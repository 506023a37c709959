//! `dgv cycle-report`: Deadline misses and the slowest cycles of recordings.

use dgv_recording as recording;

use super::Error;

use std::path::PathBuf;

use dgv_ipc::{Diagnostics, Topic};

/// The arguments of `dgv cycle-report`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// .mcap files with the diagnostics topic.
    pub files: Vec<PathBuf>,
    /// How many of the slowest cycles to list.
    #[arg(long, default_value_t = 5)]
    pub slowest: usize,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    cycle_report(&args.files, args.slowest)
}

/// One line for a cycle: wake-up latency, compute and every stage (µs).
fn describe_cycle(d: &Diagnostics) -> String {
    let us = |ns: u64| ns as f64 * 1e-3;
    let stages: Vec<String> = dgv_ipc::Stage::ALL
        .iter()
        .map(|s| format!("{} {:.0}", s.name(), us(d.stage_compute_ns[*s as usize])))
        .collect();
    format!(
        "cycle {}: wake {:.0} µs late, compute {:.0} µs [{}]",
        d.cycle_sequence,
        us(d.actual_wakeup_ns.saturating_sub(d.scheduled_wakeup_ns)),
        us(d.cycle_compute_ns),
        stages.join(", ")
    )
}

/// `p50 / p99 / max` of `ns` in µs (sorts it).
fn percentiles_us(ns: &mut [u64]) -> String {
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() - 1) as f64 * q).round() as usize] as f64 * 1e-3;
    format!("{:.0} / {:.0} / {:.0}", at(0.5), at(0.99), at(1.0))
}

fn cycle_report(files: &[PathBuf], slowest: usize) -> Result<(), Error> {
    for file in files {
        let rec = recording::Recording::open_reporting(file)?;
        let mut cycles: Vec<Diagnostics> = Vec::new();
        for m in rec.messages.iter().filter(|m| m.topic == Topic::Diagnostics) {
            cycles.push(m.decode().ok_or("bad diagnostics")?);
        }
        println!("{}: {} cycles", file.display(), cycles.len());
        let mut wake: Vec<u64> = cycles
            .iter()
            .map(|d| d.actual_wakeup_ns.saturating_sub(d.scheduled_wakeup_ns))
            .collect();
        let mut compute: Vec<u64> = cycles.iter().map(|d| d.cycle_compute_ns).collect();
        if !cycles.is_empty() {
            println!(
                "  wake-up latency p50 / p99 / max {} µs; compute p50 / p99 / max {} µs",
                percentiles_us(&mut wake),
                percentiles_us(&mut compute)
            );
        }
        for pair in cycles.windows(2) {
            let (before, d) = (&pair[0], &pair[1]);
            let missed = d
                .deadline_misses_total
                .saturating_sub(before.deadline_misses_total);
            let skipped = d
                .skipped_periods_total
                .saturating_sub(before.skipped_periods_total);
            if missed + skipped > 0 || d.cycle_sequence > before.cycle_sequence + 1 {
                println!(
                    "  miss ({missed} missed, {skipped} skipped; cycle before: {})",
                    describe_cycle(before)
                );
                println!("    {}", describe_cycle(d));
            }
        }
        cycles.sort_by_key(|d| std::cmp::Reverse(d.cycle_compute_ns));
        println!("  slowest:");
        for d in cycles.iter().take(slowest) {
            println!("    {}", describe_cycle(d));
        }
    }
    Ok(())
}
