//! One module per `dgv` subcommand, each with its `Args` and `exec`; `describe` holds the
//! decoding and printing they share.

pub mod check_config;
pub mod check_recording;
pub mod cycle_report;
pub mod echo;
pub mod export;
#[cfg(feature = "foxglove")]
pub mod foxglove;
pub mod manpages;
pub mod model;
pub mod observe;
pub mod publish;
pub mod record;
pub mod replay;
pub mod schema;
pub mod top;
#[cfg(feature = "train")]
pub mod train;

use std::sync::OnceLock;

use dgv_ipc::access::{Access, WithService};
use dgv_ipc::Topic;
use iceoryx2::prelude::*;

pub type Error = Box<dyn std::error::Error>;

static ICEORYX2_CONFIG: OnceLock<iceoryx2::config::Config> = OnceLock::new();

/// A node on service type `S` with the iceoryx2 config of the access model [`with_access`]
/// selected (iceoryx2's global config before that).
pub fn node<S: iceoryx2::service::Service>() -> Result<Node<S>, Error> {
    Ok(NodeBuilder::new()
        .config(iceoryx2_config())
        .create::<S>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?)
}

/// The iceoryx2 config of the access model [`with_access`] selected (iceoryx2's global config
/// before that).
pub fn iceoryx2_config() -> &'static iceoryx2::config::Config {
    ICEORYX2_CONFIG
        .get()
        .unwrap_or_else(|| iceoryx2::config::Config::global_config())
}

/// Runs a command's work on the service type of the access model (`--access-dir`).
pub fn with_access<W: WithService<Output = Result<(), Error>>>(
    access: &Access,
    work: W,
) -> Result<(), Error> {
    if *access == Access::Owner {
        // A damaged iceoryx2 management segment would make the node wait forever.
        for path in dgv_ipc::check_global_management_segment().map_err(|e| e.to_string())? {
            eprintln!(
                "dgv: warning: removed iceoryx2's damaged global management segment {} (iceoryx2 creates a new one)",
                path.display()
            );
        }
    }
    access.with_service(Remember(work)).map_err(|e| e.to_string())?
}

/// Remembers the access model's iceoryx2 config for [`node`], then runs the work.
struct Remember<W>(W);

impl<W: WithService> WithService for Remember<W> {
    type Output = W::Output;

    fn run<S: iceoryx2::service::Service>(self, config: &iceoryx2::config::Config) -> W::Output {
        let _ = ICEORYX2_CONFIG.set(config.clone());
        self.0.run::<S>(config)
    }
}

pub fn topic(name: &str) -> Result<Topic, Error> {
    Topic::from_suffix(name).ok_or_else(|| {
        let all: Vec<_> = Topic::ALL.iter().map(|t| t.suffix()).collect();
        format!("unknown topic `{name}`: allowed {}", all.join(", ")).into()
    })
}
