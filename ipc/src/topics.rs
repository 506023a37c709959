//! The topics of the contract, the namespace they live under, and the quality of service every
//! peer opens them with. Plain data: [`crate::ServiceNames`] (feature `transport`) turns them
//! into iceoryx2 service names.

use core::fmt;

/// Quality of service every dgv service is created and opened with.
pub mod qos {
    /// Publishers per service (a redundant driver, a replay tool, tests).
    pub const MAX_PUBLISHERS: usize = 4;
    /// Subscribers per service (drivers, monitors, recorders).
    pub const MAX_SUBSCRIBERS: usize = 16;
    /// Nodes per service.
    pub const MAX_NODES: usize = 32;
    /// Samples a late-joining subscriber receives (the newest one).
    pub const HISTORY_SIZE: usize = 1;
    /// Samples queued per subscriber; the oldest is overwritten (safe overflow).
    pub const SUBSCRIBER_BUFFER_SIZE: usize = 4;
}

/// The topics of the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// [`JointState`](crate::JointState).
    JointState,
    /// [`PerceptionPriors`](crate::PerceptionPriors).
    PerceptionPriors,
    /// [`TaskCommand`](crate::TaskCommand).
    TaskCommand,
    /// [`ActionIncrements`](crate::ActionIncrements).
    ActionIncrements,
    /// [`Diagnostics`](crate::Diagnostics).
    Diagnostics,
    /// [`ActionIncrements`](crate::ActionIncrements) that a driver actually executed (a
    /// demonstrator, a teleoperator, the simulator bridge): what recordings train on.
    /// One sample per planning period: `start_position_rad` is the commanded position at the
    /// period's start and `position_increment_rad[0]` the ΔΠ step executed over it.
    AppliedActions,
    /// [`ActionProposal`](crate::ActionProposal): a ΔΠ chunk from a policy outside dgvd.
    ActionProposal,
}

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; 7] = [
        Topic::JointState,
        Topic::PerceptionPriors,
        Topic::TaskCommand,
        Topic::ActionIncrements,
        Topic::Diagnostics,
        Topic::AppliedActions,
        Topic::ActionProposal,
    ];

    /// The last element of the service name.
    pub const fn suffix(self) -> &'static str {
        match self {
            Topic::JointState => "joint_state",
            Topic::PerceptionPriors => "perception_priors",
            Topic::TaskCommand => "task_command",
            Topic::ActionIncrements => "action_increments",
            Topic::Diagnostics => "diagnostics",
            Topic::AppliedActions => "applied_actions",
            Topic::ActionProposal => "action_proposal",
        }
    }

    /// The topic with the given suffix.
    pub fn from_suffix(suffix: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.suffix() == suffix)
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.suffix())
    }
}

/// A namespace that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NamespaceError {
    /// The rejected namespace.
    pub namespace: String,
}

impl fmt::Display for NamespaceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "namespace `{}` is invalid: allowed are 1..=64 characters of [A-Za-z0-9_-], \
             segments separated by single '/'",
            self.namespace
        )
    }
}

impl core::error::Error for NamespaceError {}

/// Checks a namespace: 1–64 characters of `[A-Za-z0-9_-]`, in `/`-separated segments.
pub fn check_namespace(namespace: &str) -> Result<(), NamespaceError> {
    let valid = !namespace.is_empty()
        && namespace.len() <= 64
        && namespace.split('/').all(|segment| {
            !segment.is_empty()
                && segment
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        });
    if valid {
        Ok(())
    } else {
        Err(NamespaceError {
            namespace: namespace.to_owned(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_namespaces_are_refused_with_the_allowed_form() {
        for bad in ["", "a//b", "/a", "a/", "sp ace", &"x".repeat(65)] {
            let err = check_namespace(bad).unwrap_err();
            assert!(err.to_string().contains("1..=64"), "{err}");
        }
        assert_eq!(check_namespace("cell-3/dgv"), Ok(()));
    }

    #[test]
    fn every_topic_is_found_by_its_suffix() {
        for topic in Topic::ALL {
            assert_eq!(Topic::from_suffix(topic.suffix()), Some(topic));
        }
    }
}
