//! # dgv-core — the DGV planning core
//!
//! The [`pipeline`] wires the stages in data-flow order: priors and joint states
//! ([`inputs`]) → graph window, perturbation and local subgraph update, GNN ([`dgv`]) →
//! safety filter ([`safety`]) → ruckig ([`time_parameterization`], over [`ruckig_shim`];
//! checked by [`plan_check`]) → action increments, with [`stop`] (and its [`hold`] message)
//! for the safe fallbacks and [`invariants`] for the checks every published message passes. [`config`] sizes it all at start-up.
//!
//! Each stage is a module with one job and sees plain data only: this crate depends on the
//! message contract (`dgv-ipc`) without its iceoryx2 transport, so the compiler keeps IPC
//! out. The daemon around it is the `dgvd` crate.
//!
//! ```
//! use dgv_core::config::Config;
//! use dgv_core::startup::build_pipeline;
//!
//! let config = Config::embedded_default().unwrap();
//! let (pipeline, limits) = build_pipeline(&config).unwrap();
//! assert!(limits.velocity_max_rad_s.iter().all(|&v| v > 0.0));
//! # drop(pipeline);
//! ```

pub mod clock;
pub mod config;
pub mod dgv;
pub mod hold;
pub mod inputs;
pub mod invariants;
pub mod pipeline;
pub mod plan_check;
pub mod ruckig_shim;
pub mod safety;
pub mod signal;
pub mod startup;
pub mod stop;
pub mod time_parameterization;
