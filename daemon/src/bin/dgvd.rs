//! `dgvd` — the DGV dual-arm planning daemon.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{CommandFactory, Parser};
use dgv_core::config::Config;
use dgv_core::signal::termination_flag;
use dgv_ipc::access::{Access, WithService};
use dgvd::namespace_lock::NamespaceLock;
use dgvd::rt_pool::RtPoolAllocator;
use dgvd::runtime::{Daemon, StartError};

// The loop thread's allocations (iceoryx2's per-loan bookkeeping) come from a preallocated
// TLSF pool instead of malloc; every other thread uses the system allocator.
#[global_allocator]
static ALLOCATOR: RtPoolAllocator<std::alloc::System> = RtPoolAllocator::new(std::alloc::System);

/// Real-time dual-arm task planner: reads joint states, perception priors and task commands
/// from shared memory (iceoryx2) and publishes time-parameterized action increments at a fixed
/// rate.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Config file, merged over the embedded default (configs/dual_panda.toml).
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// Stop after this many cycles (benchmarks); default: run until SIGINT/SIGTERM.
    #[arg(long)]
    cycles: Option<u64>,
    /// Validate the config and the files it names, then exit.
    #[arg(long)]
    check: bool,
    /// Print this command's manual page (roff, from these definitions) and exit: what the
    /// Debian package installs as dgvd(1).
    #[arg(long, hide = true)]
    manpage: bool,
}

fn load(path: Option<&PathBuf>) -> Result<Config, dgv_core::config::ConfigError> {
    match path {
        Some(p) => Config::from_file(p),
        None => Config::embedded_default(),
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.manpage {
        return match clap_mangen::Man::new(Args::command()).render(&mut std::io::stdout()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("dgvd: {e}");
                ExitCode::from(1)
            }
        };
    }
    // iceoryx2 warns when no iceoryx2.toml is installed; its defaults are what dgv expects.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let config = match load(args.config.as_ref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("dgvd: {e}");
            return ExitCode::from(2);
        }
    };
    if args.check {
        return match dgv_core::startup::build_pipeline(&config) {
            Ok(_) => {
                println!("dgvd: config, robot model and model file OK");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("dgvd: {e}");
                ExitCode::from(StartError::from(e).exit_code())
            }
        };
    }
    let access = Access::from_directory(config.access.directory.as_deref());
    if let Access::Group(dir) = &access {
        if let Err(e) = dgv_ipc::access::prepare_directory(dir) {
            eprintln!("dgvd: {e}");
            return ExitCode::from(1);
        }
    }
    // One planner per namespace: held until dgvd exits, dropped by the kernel if it dies.
    let lock = match &access {
        Access::Owner => NamespaceLock::acquire(&config.daemon.namespace),
        Access::Group(dir) => NamespaceLock::acquire_in(dir, &config.daemon.namespace),
    };
    let _namespace_lock = match lock {
        Ok(lock) => lock,
        Err(e) => {
            eprintln!("dgvd: {e}");
            return ExitCode::from(1);
        }
    };
    let stop = termination_flag();
    for warning in Daemon::apply_realtime(&config) {
        eprintln!("dgvd: warning: {warning}");
    }
    // Held until dgvd exits; the kernel lets go of it if dgvd dies.
    let _cpu_latency = match dgvd::rt::hold_cpu_latency(&config.realtime) {
        Some(Ok(hold)) => {
            eprintln!(
                "dgvd: holding {} at {} µs",
                dgvd::rt::CPU_DMA_LATENCY,
                hold.latency_us()
            );
            Some(hold)
        }
        Some(Err(warning)) => {
            eprintln!("dgvd: warning: {warning}");
            None
        }
        None => None,
    };
    // A damaged iceoryx2 management segment would make the node below wait forever.
    // (Under the group model it lives in the deployment directory, out of others' reach.)
    if access == Access::Owner {
        match dgv_ipc::check_global_management_segment() {
            Ok(removed) => {
                for path in removed {
                    eprintln!(
                    "dgvd: warning: removed iceoryx2's damaged global management segment {} (iceoryx2 creates a new one)",
                    path.display()
                );
                }
            }
            Err(e) => {
                eprintln!("dgvd: {e}");
                return ExitCode::from(1);
            }
        }
    }
    let serve = Serve {
        config: &config,
        cycles: args.cycles,
        stop,
    };
    match access.with_service(serve) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("dgvd: {e}");
            ExitCode::from(1)
        }
    }
}

/// The rest of dgvd's life on the service type the access model selects.
struct Serve<'a> {
    config: &'a Config,
    cycles: Option<u64>,
    stop: &'static std::sync::atomic::AtomicBool,
}

impl WithService for Serve<'_> {
    type Output = ExitCode;

    fn run<S: iceoryx2::service::Service>(self, iceoryx2_config: &iceoryx2::config::Config) -> ExitCode {
        let Serve { config, cycles, stop } = self;
        // A dgvd or client killed with SIGKILL leaves its shared memory behind; clean it first.
        let cleanup = dgv_ipc::remove_dead_nodes::<S>(iceoryx2_config);
        if cleanup.removed + cleanup.failed > 0 {
            eprintln!(
                "dgvd: removed the shared memory of {} dead iceoryx2 node(s){}",
                cleanup.removed,
                if cleanup.failed > 0 {
                    format!(", {} could not be removed", cleanup.failed)
                } else {
                    String::new()
                }
            );
        }
        let mut daemon = match Daemon::<S>::open(config, iceoryx2_config) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("dgvd: {e}");
                return ExitCode::from(e.exit_code());
            }
        };
        eprintln!(
        "dgvd: running at {} Hz, namespace `{}`, {} samples per hold (a plan: its periods and the brake, \
         up to {}) at {} Hz, planner: {}",
        config.daemon.rate_hz,
        config.daemon.namespace,
        config.samples_per_message(),
        dgv_ipc::limits::MAX_INCREMENT_SAMPLES,
        config.output.sample_rate_hz,
        match (config.planner.source, config.model.path.as_ref()) {
            (dgv_core::config::PlannerSource::Proposal, _) =>
                format!("proposals on `{}/action_proposal`", config.daemon.namespace),
            (_, None) => "hold (no model.path configured)".to_owned(),
            (_, Some(p)) => format!("DGV model {}", p.display()),
        },
    );
        let summary = daemon.run(stop, cycles);
        let pool = dgvd::rt_pool::stats();
        eprintln!(
            "dgvd: stopped after {} cycles ({} deadline misses, {} periods skipped); final hold published; \
         rt pool: {} loop allocations served, {} B in use, high-water {} B of {} B, {} fell back to malloc",
            summary.cycles,
            summary.deadline_misses,
            summary.skipped_periods,
            pool.served,
            pool.in_use_bytes,
            pool.high_water_bytes,
            dgvd::rt_pool::POOL_BYTES,
            pool.fallbacks
        );
        ExitCode::SUCCESS
    }
}
