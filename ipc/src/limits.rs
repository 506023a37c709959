//! Compile-time sizes of the wire contract. Changing one changes the layout: bump
//! [`CONTRACT_VERSION`](crate::CONTRACT_VERSION) with it.

/// Number of arms.
pub const ARM_COUNT: usize = 2;
/// Joints per arm (Franka Panda).
pub const JOINTS_PER_ARM: usize = 7;
/// Joints of both arms; index `arm * JOINTS_PER_ARM + joint`.
pub const JOINT_COUNT: usize = ARM_COUNT * JOINTS_PER_ARM;
/// Most objects one [`PerceptionPriors`](crate::PerceptionPriors) message can carry.
pub const MAX_OBJECTS: usize = 64;
/// Affordance scores per object (see [`Affordance`](crate::Affordance)).
pub const AFFORDANCE_COUNT: usize = 8;
/// Most driver-rate samples in one [`ActionIncrements`](crate::ActionIncrements): two 10 Hz
/// periods at 1 kHz, so one missed planning cycle is still covered.
pub const MAX_INCREMENT_SAMPLES: usize = 200;
/// Most ΔΠ steps one [`ActionProposal`](crate::ActionProposal) can carry (1.6 s at 20 Hz).
pub const MAX_PROPOSAL_STEPS: usize = 32;
/// Bytes of UTF-8 instruction text in a [`TaskCommand`](crate::TaskCommand).
pub const INSTRUCTION_CAPACITY: usize = 256;
/// Pipeline stages timed in [`Diagnostics`](crate::Diagnostics) (see [`Stage`](crate::Stage)).
pub const STAGE_COUNT: usize = 8;
/// Rejection classes counted in [`Diagnostics`](crate::Diagnostics) (see
/// [`RejectReason`](crate::RejectReason)).
pub const REJECT_REASON_COUNT: usize = 16;
/// Safety-filter intervention classes counted in [`Diagnostics`](crate::Diagnostics) (see
/// [`SafetyReason`](crate::SafetyReason)).
pub const SAFETY_REASON_COUNT: usize = 8;
