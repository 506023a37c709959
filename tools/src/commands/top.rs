//! `dgv top`: Live cycle statistics from the daemon's diagnostics.

use super::Error;
use super::{node, with_access};
use dgv_ipc::access::{Access, WithService};

use std::time::Duration;

use crate::describe::*;
use dgv_core::clock::monotonic_ns;
use dgv_ipc::{open_subscriber, Diagnostics, ServiceNames, Stage};

/// The arguments of `dgv top`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Seconds between reports.
    #[arg(long, default_value_t = 1.0)]
    pub interval_s: f64,
    /// Stop after this many reports.
    #[arg(long)]
    pub reports: Option<u64>,
}

pub fn exec(names: &ServiceNames, access: &Access, args: &Args) -> Result<(), Error> {
    with_access(access, Top { names, args })
}

struct Top<'a> {
    names: &'a ServiceNames,
    args: &'a Args,
}

impl WithService for Top<'_> {
    type Output = Result<(), Error>;

    fn run<S: iceoryx2::service::Service>(self, _: &iceoryx2::config::Config) -> Self::Output {
        top::<S>(self.names, self.args.interval_s, self.args.reports)
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn top<S: iceoryx2::service::Service>(
    names: &ServiceNames,
    interval_s: f64,
    reports: Option<u64>,
) -> Result<(), Error> {
    let node = node::<S>()?;
    let sub = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics)?;
    let mut latencies = Vec::new();
    let mut computes = Vec::new();
    let mut last: Option<Diagnostics> = None;
    let mut report_start = monotonic_ns();
    // Cycle rate from the sequence numbers: a monitor that misses samples still reports the
    // daemon's true rate (latency percentiles are over the samples it did receive).
    let mut window_first_cycle: Option<u64> = None;
    let mut done = 0;
    println!(
        "{:>8} {:>7} {:>10} {:>10} {:>10} {:>10} {:>7} {:>7} {:>8} {:>8}  status",
        "cycle",
        "Hz",
        "wake_p50us",
        "wake_p99us",
        "wake_maxus",
        "comp_p50us",
        "misses",
        "skipped",
        "rejected",
        "objects"
    );
    loop {
        while let Some(sample) = sub.receive().map_err(|e| format!("receive: {e:?}"))? {
            let d = *sample.payload();
            latencies.push((d.actual_wakeup_ns as f64 - d.scheduled_wakeup_ns as f64) / 1e3);
            computes.push(d.cycle_compute_ns as f64 / 1e3);
            window_first_cycle.get_or_insert(d.cycle_sequence);
            last = Some(d);
        }
        let now = monotonic_ns();
        if (now - report_start) as f64 / 1e9 >= interval_s {
            let elapsed_s = (now - report_start) as f64 / 1e9;
            latencies.sort_by(f64::total_cmp);
            computes.sort_by(f64::total_cmp);
            match &last {
                Some(d) => println!(
                    "{:>8} {:>7.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>7} {:>7} {:>8} {:>8}  {} stages_us[{}]",
                    d.cycle_sequence,
                    (d.cycle_sequence - window_first_cycle.unwrap_or(d.cycle_sequence)) as f64
                        / elapsed_s,
                    percentile(&latencies, 0.5),
                    percentile(&latencies, 0.99),
                    latencies.last().copied().unwrap_or(f64::NAN),
                    percentile(&computes, 0.5),
                    d.deadline_misses_total,
                    d.skipped_periods_total,
                    d.rejected_total.iter().sum::<u64>(),
                    d.object_count,
                    status_text(d.status, d.reason),
                    Stage::ALL.iter().map(|s| format!("{s}={:.1}", d.stage_compute_ns[*s as usize] as f64 / 1e3)).collect::<Vec<_>>().join(" "),
                ),
                None => println!("(no diagnostics on `{}` yet — is dgvd running with namespace `{}`?)", names.diagnostics.as_str(), names.diagnostics.as_str().rsplit_once('/').map_or("", |p| p.0)),
            }
            latencies.clear();
            computes.clear();
            report_start = now;
            window_first_cycle = last.map(|d| d.cycle_sequence);
            done += 1;
            if reports.is_some_and(|r| done >= r) {
                return Ok(());
            }
        }
        if node.wait(Duration::from_millis(1)).is_err() {
            return Ok(());
        }
    }
}
