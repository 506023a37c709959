//! # dgv-tools — clients of the dgvd contract
//!
//! The `dgv` binary (echo, pub, top, record, replay, check-config, schema, model) and the
//! [`recording`] format the recorder, the replayer, the trainer and the determinism and
//! safety-invariant checks share.

pub mod recording;
