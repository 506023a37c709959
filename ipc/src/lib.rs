//! # dgv-ipc — the wire contract of `dgvd`
//!
//! Every message that crosses shared memory between `dgvd`, the arm drivers, the perception
//! front end and the tools is defined here, once:
//!
//! | service (under a namespace) | type | direction |
//! |---|---|---|
//! | `joint_state` | [`JointState`] | driver → dgvd |
//! | `perception_priors` | [`PerceptionPriors`] | perception (VLM) → dgvd |
//! | `task_command` | [`TaskCommand`] | operator → dgvd |
//! | `action_increments` | [`ActionIncrements`] | dgvd → drivers |
//! | `diagnostics` | [`Diagnostics`] | dgvd → monitors |
//! | `applied_actions` | [`ActionIncrements`] | executing driver → recorders |
//! | `action_proposal` | [`ActionProposal`] | outside policy → dgvd |
//!
//! All types are `#[repr(C)]`, contain only fixed-size arrays of plain numbers (sized by the
//! constants in [`limits`]), have no implicit padding, and carry an explicit versioned
//! iceoryx2 type name (`dgv.v1.*`), so that a C or Python peer with the same layout
//! interoperates. [`layout`] describes every field (offset, size, element type) so that mirrors
//! in other languages can be checked against it (`dgv schema --json`).
//!
//! The contract itself is plain data and needs no transport. The `transport` feature adds
//! what peers need to exchange it over iceoryx2: the `ZeroCopySend` impls, [`ServiceNames`]
//! and the port openers, and the access model (`access`): iceoryx2's own owner-only
//! service type, or `access::GroupService` under a deployment directory shared with one
//! group. The planning core (`dgv-core`) uses the contract without it, so the compiler
//! keeps IPC out of the stages.
//!
//! ```
//! use dgv_ipc::{JointState, Topic, limits::JOINT_COUNT};
//!
//! assert_eq!(Topic::JointState.suffix(), "joint_state");
//! assert!(dgv_ipc::check_namespace("cell-3/dgv").is_ok());
//!
//! let mut state = JointState::zeroed();
//! state.position_rad = [0.1; JOINT_COUNT];
//! state.arm_valid = [1, 1];
//! assert!(state.validate().is_ok());
//! state.velocity_rad_s[3] = f64::NAN;
//! assert_eq!(state.validate(), Err(dgv_ipc::RejectReason::NonFinite));
//! ```

#[cfg(feature = "transport")]
pub mod access;
pub mod codes;
pub mod layout;
pub mod limits;
#[cfg(feature = "transport")]
mod management;
mod messages;
#[cfg(feature = "transport")]
mod services;
mod topics;
mod validate;

pub use codes::{
    Affordance, Arms, InputFlags, PlannerStatus, RejectReason, SafetyReason, Stage, StatusReason,
    TaskCommandKind,
};
#[cfg(feature = "transport")]
pub use management::{
    check_global_management_in, check_global_management_segment, ManagementSegmentError,
    GLOBAL_MANAGEMENT_SEGMENT_BYTES,
};
pub use messages::{
    ActionIncrements, ActionProposal, Diagnostics, JointState, ObjectPrior, PerceptionPriors, TaskCommand,
};
#[cfg(feature = "transport")]
pub use services::{
    count_dead_nodes, open_publisher, open_subscriber, publisher_count, remove_dead_nodes, DeadNodeCleanup,
    OpenPortError, ServiceNames,
};
pub use topics::{check_namespace, qos, NamespaceError, Topic};
pub use validate::{MAX_GRIPPER_WIDTH_M, MAX_OBJECT_EXTENT_M, QUATERNION_NORM_TOLERANCE};

/// Version of the wire contract; part of every iceoryx2 type name (`dgv.v1.…`).
pub const CONTRACT_VERSION: u32 = 1;
