//! Numeric codes carried in the messages as `u32` (never as Rust enums, so that a bad value
//! from a peer is a rejectable number, not undefined behaviour).

macro_rules! wire_code {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $value:expr => $text:expr,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $value,)+
        }

        impl $name {
            /// Every code, in wire order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];

            /// The code for a wire value, `None` when the value is not defined.
            pub const fn from_u32(value: u32) -> Option<Self> {
                match value {
                    $($value => Some($name::$variant),)+
                    _ => None,
                }
            }

            /// The wire value.
            pub const fn as_u32(self) -> u32 {
                self as u32
            }

            /// Short snake_case name, as printed by the tools.
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

wire_code! {
    /// What the planner is doing; [`ActionIncrements::status`](crate::ActionIncrements).
    /// The zero value is `Hold`, so a zeroed message is the safe one.
    PlannerStatus {
        /// Stay where the hold began: brake to standstill (zero increments once at rest), and
        /// over a streak of holds return small drifts to that standstill position.
        Hold = 0 => "hold",
        /// Following a plan from the planning core.
        Planning = 1 => "planning",
        /// Decelerating to standstill because an input went missing or stale.
        Brake = 2 => "brake",
        /// An internal fault; the samples hold position.
        Fault = 3 => "fault",
    }
}

wire_code! {
    /// Why the planner is in its status; [`ActionIncrements::reason`](crate::ActionIncrements).
    StatusReason {
        /// Nothing to report (normal planning).
        None = 0 => "none",
        /// No task was started (or the last one was stopped).
        NoTask = 1 => "no_task",
        /// No model is configured: the planner is the hold fallback.
        NoModel = 2 => "no_model",
        /// No joint state was ever received.
        JointStateMissing = 3 => "joint_state_missing",
        /// The newest joint state is older than `inputs.joint_state_max_age_ms`.
        JointStateStale = 4 => "joint_state_stale",
        /// The newest joint state was rejected by validation.
        JointStateRejected = 5 => "joint_state_rejected",
        /// A task command asked to hold.
        OperatorHold = 6 => "operator_hold",
        /// The daemon is shutting down (final message).
        Shutdown = 7 => "shutdown",
        /// Priors are older than `inputs.priors_hold_after_ms`.
        PriorsStale = 8 => "priors_stale",
        /// The safety filter refused the plan.
        SafetyHold = 9 => "safety_hold",
        /// A driver reported an arm as invalid.
        ArmInvalid = 10 => "arm_invalid",
        /// `planner.source = "proposal"` and no proposal was accepted since the task started.
        ProposalMissing = 11 => "proposal_missing",
        /// The newest proposal is older than `inputs.proposal_max_age_ms`.
        ProposalStale = 12 => "proposal_stale",
        /// The newest proposal was computed from a joint state more than
        /// `inputs.proposal_joint_state_max_age_ms` older than the newest one (or from one
        /// dgvd no longer knows), or its steps have all elapsed.
        ProposalOutdated = 13 => "proposal_outdated",
    }
}

wire_code! {
    /// The command in a [`TaskCommand`](crate::TaskCommand).
    TaskCommandKind {
        /// Start (or restart) the task given by the instruction.
        Start = 1 => "start",
        /// Stop the task; the planner holds.
        Stop = 2 => "stop",
        /// Hold position, keep the task.
        Hold = 3 => "hold",
        /// Forget the task and the graph window.
        Reset = 4 => "reset",
    }
}

wire_code! {
    /// Classes of rejected input, counted per class in
    /// [`Diagnostics::rejected_total`](crate::Diagnostics).
    RejectReason {
        /// A NaN or infinite number.
        NonFinite = 0 => "non_finite",
        /// A quaternion whose norm is not 1 (± 1e-3), or zero.
        QuaternionNotUnit = 1 => "quaternion_not_unit",
        /// More objects than the configured maximum.
        TooManyObjects = 2 => "too_many_objects",
        /// A box with a negative or absurd (> 10 m) extent.
        BadBox = 3 => "bad_box",
        /// α, confidence or an affordance score outside [0, 1], or a flag not 0/1.
        ScoreOutOfRange = 4 => "score_out_of_range",
        /// A joint position outside the URDF limits.
        JointOutOfLimits = 5 => "joint_out_of_limits",
        /// A timestamp older than the previous message's.
        TimestampBackwards = 6 => "timestamp_backwards",
        /// A sequence number already seen (duplicate or reordered).
        SequenceDuplicate = 7 => "sequence_duplicate",
        /// Instruction text that is not valid UTF-8 or longer than its buffer.
        InvalidUtf8 = 8 => "invalid_utf8",
        /// An arm mask other than left, right or both, or an object held by an arm that does
        /// not exist.
        UnknownArm = 9 => "unknown_arm",
        /// A command code that is not defined.
        UnknownCommand = 10 => "unknown_command",
        /// A timestamp in the future (beyond clock-skew tolerance).
        TimestampInFuture = 11 => "timestamp_in_future",
        /// A joint velocity beyond the URDF limit.
        JointVelocityOutOfLimits = 12 => "joint_velocity_out_of_limits",
        /// A gripper width outside [0, 0.1] m.
        GripperOutOfRange = 13 => "gripper_out_of_range",
        /// An [`ActionProposal`](crate::ActionProposal) with a horizon outside
        /// 1..=`MAX_PROPOSAL_STEPS`, a step period other than the planning period, a gripper
        /// command outside [0, 1] or a step faster than the joint's velocity limit.
        ProposalOutOfRange = 14 => "proposal_out_of_range",
    }
}

wire_code! {
    /// Classes of safety-filter intervention, counted per class in
    /// [`Diagnostics::safety_interventions_total`](crate::Diagnostics).
    SafetyReason {
        /// A target beyond a position limit was clamped.
        PositionLimit = 0 => "position_limit",
        /// The chunk was slowed to respect velocity limits.
        VelocityLimit = 1 => "velocity_limit",
        /// The chunk was slowed to respect acceleration limits.
        AccelerationLimit = 2 => "acceleration_limit",
        /// The chunk was slowed to respect jerk limits.
        JerkLimit = 3 => "jerk_limit",
        /// Self-collision within the margin: shortened or held.
        SelfCollision = 4 => "self_collision",
        /// Arm–arm collision within the margin: shortened or held.
        InterArmCollision = 5 => "inter_arm_collision",
        /// Arm–object collision within the margin: shortened or held.
        ObjectCollision = 6 => "object_collision",
        /// The model output was not finite: held.
        NonFiniteOutput = 7 => "non_finite_output",
    }
}

wire_code! {
    /// Pipeline stages timed in [`Diagnostics::stage_compute_ns`](crate::Diagnostics).
    Stage {
        /// Draining and validating the subscriptions.
        Inputs = 0 => "inputs",
        /// Appending the new step to the graph window.
        GraphWindow = 1 => "graph_window",
        /// Perturbation metric and local subgraph update.
        SubgraphUpdate = 2 => "subgraph_update",
        /// GNN inference.
        Gnn = 3 => "gnn",
        /// Safety filter.
        SafetyFilter = 4 => "safety_filter",
        /// Time parameterization (ruckig).
        TimeParameterization = 5 => "time_parameterization",
        /// Loaning and publishing the outputs.
        Publish = 6 => "publish",
        /// Everything else in the cycle.
        Other = 7 => "other",
    }
}

wire_code! {
    /// Indices into [`ObjectPrior::affordance`](crate::ObjectPrior) (paper: f²).
    Affordance {
        /// Can be grasped.
        Graspable = 0 => "graspable",
        /// Can be lifted.
        Liftable = 1 => "liftable",
        /// Can be pushed.
        Pushable = 2 => "pushable",
        /// Can be handed from one arm to the other.
        HandOver = 3 => "hand_over",
        /// Can be inserted (a peg).
        Insertable = 4 => "insertable",
        /// Receives an insertion (a hole).
        Receptacle = 5 => "receptacle",
        /// A surface things can be placed on.
        Support = 6 => "support",
        /// Something to avoid.
        Obstacle = 7 => "obstacle",
    }
}

/// Which arm(s) a [`TaskCommand`](crate::TaskCommand) uses: a bit mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Arms;

impl Arms {
    /// Arm 0 ("left" in robosuite's opposed layout: `robot0`).
    pub const LEFT: u32 = 1;
    /// Arm 1 (`robot1`).
    pub const RIGHT: u32 = 2;
    /// Both arms.
    pub const BOTH: u32 = Self::LEFT | Self::RIGHT;

    /// Whether a wire mask names one or both arms and nothing else.
    pub const fn is_valid(mask: u32) -> bool {
        mask != 0 && mask & !Self::BOTH == 0
    }
}

/// Bits of [`ActionIncrements::input_flags`](crate::ActionIncrements) and
/// [`Diagnostics::input_flags`](crate::Diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputFlags;

impl InputFlags {
    /// No new priors within `inputs.priors_max_age_ms`: the last objects are kept.
    pub const PRIORS_INHERITED: u32 = 1 << 0;
    /// No priors received yet.
    pub const PRIORS_MISSING: u32 = 1 << 1;
    /// The joint state is older than its limit.
    pub const JOINT_STATE_STALE: u32 = 1 << 2;
    /// No task is active.
    pub const NO_TASK: u32 = 1 << 3;
    /// The previous cycle overran its period (periods were skipped).
    pub const OVERRUN: u32 = 1 << 4;
    /// The plan starts at the measured position: the driver reported no commanded point, or
    /// one further than `inputs.commanded_max_deviation_rad` from the measured position.
    pub const PLAN_FROM_MEASURED: u32 = 1 << 5;
}
