//! One module per `dgv` subcommand, each with its `Args` and `exec`; `describe` holds the
//! decoding and printing they share.

pub mod check_config;
pub mod check_recording;
pub mod cycle_report;
pub mod describe;
pub mod echo;
pub mod export;
pub mod foxglove;
pub mod model;
pub mod publish;
pub mod record;
pub mod replay;
pub mod schema;
pub mod top;
pub mod train;

use dgv_ipc::Topic;
use iceoryx2::prelude::*;

pub type Error = Box<dyn std::error::Error>;

pub fn node() -> Result<Node<ipc::Service>, Error> {
    // A damaged iceoryx2 management segment would make the node wait forever.
    for path in dgv_ipc::check_global_management_segment().map_err(|e| e.to_string())? {
        eprintln!(
            "dgv: warning: removed iceoryx2's damaged global management segment {} (iceoryx2 creates a new one)",
            path.display()
        );
    }
    Ok(NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?)
}

pub fn topic(name: &str) -> Result<Topic, Error> {
    Topic::from_suffix(name).ok_or_else(|| {
        let all: Vec<_> = Topic::ALL.iter().map(|t| t.suffix()).collect();
        format!("unknown topic `{name}`: allowed {}", all.join(", ")).into()
    })
}
