//! # dgv-tools — clients of the dgvd contract
//!
//! The `dgv` binary (echo, pub, top, record, replay, check-config, schema, model, train, export,
//! foxglove), the [`recording`] format the recorder, the replayer, the [`train`]er and the
//! determinism and safety-invariant checks share, the [`dataset`] of training episodes, and the
//! `foxglove` form of dgv's messages.
//!
//! Features (both default): `train` (the trainer and `dgv model eval`, candle) and `foxglove`
//! (`dgv foxglove`, `dgv export --foxglove`). Without them `dgv` is the plain IPC client:
//! `cargo build -p dgv-tools --no-default-features`.

pub mod dataset;
#[cfg(feature = "foxglove")]
pub mod foxglove;
pub mod lerobot;
pub mod plot;
pub mod recording;
pub mod safety_check;
#[cfg(feature = "train")]
pub mod train;
