//! # dgv-daemon — the DGV planning daemon as a library
//!
//! The [`pipeline`] wires the stages in data-flow order; each stage is a module with one job
//! and sees plain data only. [`runtime`] is the daemon around it (IPC, loop clock, lifecycle)
//! and the `dgvd` binary is a thin CLI over [`runtime::Daemon`].

pub mod clock;
pub mod collision;
pub mod config;
pub mod dgv;
pub mod hold;
pub mod inputs;
pub mod invariants;
pub mod kinematics;
pub mod namespace_lock;
pub mod pipeline;
pub mod robot;
pub mod robot_description;
pub mod rt;
pub mod rt_pool;
pub mod ruckig_shim;
pub mod runtime;
pub mod safety;
pub mod segment_box;
pub mod time_parameterization;
