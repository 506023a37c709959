//! # dgv-tools — clients of the dgvd contract
//!
//! The `dgv` binary (echo, pub, top, record, replay, check-config, check-recording, schema,
//! model, train, export, foxglove) and the library its commands call: the [`dataset`] of
//! training episodes, the LeRobot export ([`lerobot`]), the [`safety_check`] over recordings,
//! what `dgv pub` sends ([`publish`], its JSON lines in [`json`]),
//! loss [`plot`]s, the trainer (`train`) and the `foxglove` form of dgv's messages. Recordings
//! themselves are the `dgv-recording` crate.
//!
//! Features (both default): `train` (the trainer and `dgv model eval`, candle) and `foxglove`
//! (`dgv foxglove`, `dgv export --foxglove`). Without them `dgv` is the plain IPC client:
//! `cargo build -p dgv-tools --no-default-features`.

pub mod dataset;
#[cfg(feature = "foxglove")]
pub mod foxglove;
pub mod json;
pub mod lerobot;
pub mod plot;
pub mod publish;
pub mod safety_check;
#[cfg(feature = "train")]
pub mod train;
