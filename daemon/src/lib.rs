//! # dgvd — the DGV planning daemon
//!
//! The daemon around the planning core (`dgv-core`): [`runtime`] opens the iceoryx2 ports,
//! runs the loop clock and the lifecycle `new → run → shutdown`; [`rt`] sets up real-time
//! scheduling, [`rt_pool`] is the loop thread's fixed allocator, and [`namespace_lock`] keeps
//! one dgvd per namespace. The `dgvd` binary is a thin CLI over [`runtime::Daemon`].

pub mod namespace_lock;
pub mod rt;
pub mod rt_pool;
pub mod runtime;
