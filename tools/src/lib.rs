//! # dgv-tools — clients of the dgvd contract
//!
//! The `dgv` binary (echo, pub, top, record, replay, check-config, schema, model, train, export,
//! foxglove), the [`recording`] format the recorder, the replayer, the [`train`]er and the
//! determinism and safety-invariant checks share, and the [`foxglove`] form of dgv's messages.

pub mod foxglove;
pub mod lerobot;
pub mod plot;
pub mod recording;
pub mod train;
