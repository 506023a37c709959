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
