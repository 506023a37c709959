//! Service names under a namespace, and the one place that opens ports with the contract's
//! quality of service (so every process, Rust or Python, opens the same service the same way).

use core::fmt;

use crate::topics::{check_namespace, qos, NamespaceError, Topic};

use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::service_name::ServiceName;

/// The service name of every topic under one namespace (`<namespace>/<topic>`).
#[derive(Debug, Clone)]
pub struct ServiceNames {
    /// `<namespace>/joint_state`
    pub joint_state: ServiceName,
    /// `<namespace>/perception_priors`
    pub perception_priors: ServiceName,
    /// `<namespace>/task_command`
    pub task_command: ServiceName,
    /// `<namespace>/action_increments`
    pub action_increments: ServiceName,
    /// `<namespace>/diagnostics`
    pub diagnostics: ServiceName,
    /// `<namespace>/applied_actions`
    pub applied_actions: ServiceName,
    /// `<namespace>/action_proposal`
    pub action_proposal: ServiceName,
}

impl ServiceNames {
    /// Names under `namespace` (1–64 characters of `[A-Za-z0-9_-]`, `/`-separated segments).
    pub fn new(namespace: &str) -> Result<Self, NamespaceError> {
        check_namespace(namespace)?;
        let error = || NamespaceError {
            namespace: namespace.to_owned(),
        };
        let name =
            |topic: Topic| ServiceName::new(&format!("{namespace}/{}", topic.suffix())).map_err(|_| error());
        Ok(Self {
            joint_state: name(Topic::JointState)?,
            perception_priors: name(Topic::PerceptionPriors)?,
            task_command: name(Topic::TaskCommand)?,
            action_increments: name(Topic::ActionIncrements)?,
            diagnostics: name(Topic::Diagnostics)?,
            applied_actions: name(Topic::AppliedActions)?,
            action_proposal: name(Topic::ActionProposal)?,
        })
    }

    /// The service name of `topic`.
    pub fn of(&self, topic: Topic) -> &ServiceName {
        match topic {
            Topic::JointState => &self.joint_state,
            Topic::PerceptionPriors => &self.perception_priors,
            Topic::TaskCommand => &self.task_command,
            Topic::ActionIncrements => &self.action_increments,
            Topic::Diagnostics => &self.diagnostics,
            Topic::AppliedActions => &self.applied_actions,
            Topic::ActionProposal => &self.action_proposal,
        }
    }
}

/// Why a publisher or subscriber could not be opened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OpenPortError {
    /// The service that failed.
    pub service: String,
    /// What failed, in words.
    pub what: String,
}

impl fmt::Display for OpenPortError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot open service `{}`: {}", self.service, self.what)
    }
}

impl core::error::Error for OpenPortError {}

fn describe_open_error(error: &PublishSubscribeOpenOrCreateError) -> String {
    use PublishSubscribeOpenError as E;
    match error {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(E::IncompatibleTypes) => {
            "the service exists with a different message type — the peer speaks another \
             contract version (this side: dgv.v1)"
                .to_owned()
        }
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            E::ServiceInCorruptedState | E::VersionMismatch,
        ) => "the service was created by an incompatible iceoryx2 version or is corrupted \
              (remove stale files under /tmp/iceoryx2 once no peer runs)"
            .to_owned(),
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(E::InsufficientPermissions) => {
            "insufficient permissions on the shared memory (run as the dgvd user or group)".to_owned()
        }
        other => format!("{other:?}"),
    }
}

fn open_service<S: iceoryx2::service::Service, T: fmt::Debug + ZeroCopySend>(
    node: &Node<S>,
    name: &ServiceName,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>, OpenPortError> {
    node.service_builder(name)
        .publish_subscribe::<T>()
        .max_publishers(qos::MAX_PUBLISHERS)
        .max_subscribers(qos::MAX_SUBSCRIBERS)
        .max_nodes(qos::MAX_NODES)
        .history_size(qos::HISTORY_SIZE)
        .subscriber_max_buffer_size(qos::SUBSCRIBER_BUFFER_SIZE)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| OpenPortError {
            service: name.as_str().to_owned(),
            what: describe_open_error(&e),
        })
}

/// Opens (creating when needed) the service `name` for `T` and a publisher on it that never
/// blocks: a subscriber with a full buffer loses its oldest sample, the publisher goes on.
pub fn open_publisher<S: iceoryx2::service::Service, T: fmt::Debug + ZeroCopySend>(
    node: &Node<S>,
    name: &ServiceName,
) -> Result<Publisher<S, T, ()>, OpenPortError> {
    open_service::<S, T>(node, name)?
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| OpenPortError {
            service: name.as_str().to_owned(),
            what: format!("publisher: {e:?}"),
        })
}

/// Publishers now on the service `name` for `T` (opening or creating it): a driver checks that
/// `action_increments` has at most one, its dgvd.
pub fn publisher_count<S: iceoryx2::service::Service, T: fmt::Debug + ZeroCopySend>(
    node: &Node<S>,
    name: &ServiceName,
) -> Result<usize, OpenPortError> {
    use iceoryx2::service::port_factory::PortFactory;
    Ok(open_service::<S, T>(node, name)?
        .dynamic_config()
        .number_of_publishers())
}

/// Opens (creating when needed) the service `name` for `T` and a subscriber on it.
pub fn open_subscriber<S: iceoryx2::service::Service, T: fmt::Debug + ZeroCopySend>(
    node: &Node<S>,
    name: &ServiceName,
) -> Result<Subscriber<S, T, ()>, OpenPortError> {
    open_service::<S, T>(node, name)?
        .subscriber_builder()
        .create()
        .map_err(|e| OpenPortError {
            service: name.as_str().to_owned(),
            what: format!("subscriber: {e:?}"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn namespaces_prefix_every_service_name() {
        let names = ServiceNames::new("cell-3/dgv").unwrap();
        for topic in Topic::ALL {
            assert_eq!(names.of(topic).as_str(), format!("cell-3/dgv/{}", topic.suffix()));
        }
        assert!(ServiceNames::new("a//b").is_err());
    }
}

/// What [`remove_dead_nodes`] found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeadNodeCleanup {
    /// Dead nodes whose shared memory was removed.
    pub removed: usize,
    /// Dead nodes that could not be removed (no permission, or another process was at it).
    pub failed: usize,
}

/// Removes the shared memory of every iceoryx2 node whose process died without cleaning up
/// (a SIGKILLed `dgvd` or client), so a restarted daemon starts from clean services.
/// `config` is the iceoryx2 config the peers share (`Config::global_config()` for the owner
/// access model).
pub fn remove_dead_nodes<S: iceoryx2::service::Service>(config: &Config) -> DeadNodeCleanup {
    let mut found = DeadNodeCleanup::default();
    let _ = Node::<S>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => found.removed += 1,
                Err(_) => found.failed += 1,
            }
        }
        CallbackProgression::Continue
    });
    found
}

/// Dead nodes currently listed (for tests and diagnostics).
pub fn count_dead_nodes<S: iceoryx2::service::Service>(config: &Config) -> usize {
    let mut dead = 0;
    let _ = Node::<S>::list(config, |state| {
        dead += matches!(state, NodeState::Dead(_)) as usize;
        CallbackProgression::Continue
    });
    dead
}
