//! Machine-readable layout of every message (offsets, sizes, element types, array shapes), so
//! mirrors in other languages can be checked against the Rust definition instead of trusted.
//!
//! ```
//! let types = dgv_ipc::layout::all();
//! let joint_state = types.iter().find(|t| t.rust_name == "JointState").unwrap();
//! assert_eq!(joint_state.type_name, "dgv.v1.JointState");
//! assert_eq!(joint_state.fields[2].name, "position_rad");
//! assert_eq!(joint_state.fields[2].shape, vec![14]);
//! ```

use core::mem::{align_of, offset_of, size_of};

use crate::messages::{
    ActionIncrements, ActionProposal, Diagnostics, JointState, ObjectPrior, PerceptionPriors, TaskCommand,
};

/// A type that may appear as a field of a wire message.
pub trait WireField {
    /// Scalar element name: `u8`, `u32`, `u64`, `f64` or a message type name.
    const ELEMENT: &'static str;
    /// Array dimensions, outermost first (empty for a scalar).
    fn shape() -> Vec<usize> {
        Vec::new()
    }
}

macro_rules! wire_scalar {
    ($($ty:ty),+) => {$(impl WireField for $ty { const ELEMENT: &'static str = stringify!($ty); })+};
}
wire_scalar!(u8, u32, u64, f64);

impl WireField for ObjectPrior {
    const ELEMENT: &'static str = "ObjectPrior";
}

impl<T: WireField, const N: usize> WireField for [T; N] {
    const ELEMENT: &'static str = T::ELEMENT;
    fn shape() -> Vec<usize> {
        let mut shape = vec![N];
        shape.extend(T::shape());
        shape
    }
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldLayout {
    /// Field name, as in Rust.
    pub name: &'static str,
    /// Byte offset from the start of the message.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// Scalar element type.
    pub element: &'static str,
    /// Array dimensions, outermost first (empty for a scalar).
    pub shape: Vec<usize>,
}

/// One message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeLayout {
    /// Rust type name.
    pub rust_name: &'static str,
    /// iceoryx2 type name (what peers must announce).
    pub type_name: &'static str,
    /// Size in bytes.
    pub size: usize,
    /// Alignment in bytes.
    pub align: usize,
    /// Fields in memory order.
    pub fields: Vec<FieldLayout>,
}

fn field<S, F: WireField>(_project: fn(&S) -> &F, name: &'static str, offset: usize) -> FieldLayout {
    FieldLayout {
        name,
        offset,
        size: size_of::<F>(),
        element: F::ELEMENT,
        shape: F::shape(),
    }
}

macro_rules! describe {
    ($ty:ident { $($field:ident),+ $(,)? }) => {
        TypeLayout {
            rust_name: stringify!($ty),
            type_name: <$ty>::TYPE_NAME,
            size: size_of::<$ty>(),
            align: align_of::<$ty>(),
            fields: vec![$(field(|m: &$ty| &m.$field, stringify!($field), offset_of!($ty, $field)),)+],
        }
    };
}

/// Layouts of every wire type, nested types before the types that contain them.
pub fn all() -> Vec<TypeLayout> {
    vec![
        describe!(JointState {
            sequence,
            timestamp_ns,
            position_rad,
            velocity_rad_s,
            gripper_width_m,
            commanded_position_rad,
            commanded_velocity_rad_s,
            commanded_acceleration_rad_s2,
            arm_valid,
            commanded_valid,
            reserved
        }),
        describe!(ObjectPrior {
            id,
            class_id,
            pose,
            box_m,
            affordance,
            alignment,
            confidence,
            target,
            held_by,
            reserved
        }),
        describe!(PerceptionPriors {
            sequence,
            timestamp_ns,
            object_count,
            reserved,
            objects
        }),
        describe!(TaskCommand {
            sequence,
            timestamp_ns,
            task_id,
            command,
            arms,
            instruction_len,
            reserved,
            instruction
        }),
        describe!(ActionIncrements {
            cycle_sequence,
            joint_state_sequence,
            priors_sequence,
            task_id,
            t0_ns,
            sample_period_ns,
            sample_count,
            status,
            reason,
            input_flags,
            start_position_rad,
            gripper_command,
            position_increment_rad,
            velocity_rad_s
        }),
        describe!(ActionProposal {
            sequence,
            timestamp_ns,
            joint_state_sequence,
            source_id,
            step_period_ns,
            horizon,
            reserved,
            gripper_command,
            position_increment_rad
        }),
        describe!(Diagnostics {
            cycle_sequence,
            scheduled_wakeup_ns,
            actual_wakeup_ns,
            cycle_compute_ns,
            stage_compute_ns,
            deadline_misses_total,
            skipped_periods_total,
            stale_joint_state_total,
            stale_priors_total,
            joint_states_received_total,
            priors_received_total,
            task_commands_received_total,
            sequence_gaps_total,
            rejected_total,
            safety_interventions_total,
            perturbed_node_count,
            object_count,
            status,
            reason,
            input_flags,
            brakes_replaced_by_hold_total
        }),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_is_densely_packed_with_no_implicit_padding() {
        for ty in all() {
            let mut expected_offset = 0;
            for f in &ty.fields {
                assert_eq!(
                    f.offset, expected_offset,
                    "{}.{} has padding before it",
                    ty.rust_name, f.name
                );
                expected_offset += f.size;
            }
            assert_eq!(expected_offset, ty.size, "{} has trailing padding", ty.rust_name);
        }
    }

    #[test]
    fn every_type_name_is_versioned_and_matches_the_rust_name() {
        for ty in all() {
            assert_eq!(
                ty.type_name,
                format!("dgv.v{}.{}", crate::CONTRACT_VERSION, ty.rust_name)
            );
        }
    }

    #[test]
    fn nested_arrays_report_their_full_shape() {
        let inc = all()
            .into_iter()
            .find(|t| t.rust_name == "ActionIncrements")
            .unwrap();
        let f = inc
            .fields
            .iter()
            .find(|f| f.name == "position_increment_rad")
            .unwrap();
        assert_eq!(
            f.shape,
            vec![crate::limits::MAX_INCREMENT_SAMPLES, crate::limits::JOINT_COUNT]
        );
        assert_eq!(f.element, "f64");
    }
}
