//! Any text as a dgvd config file: parsed and checked, or refused with an error that names a
//! key; never a panic, and what is accepted is within the documented ranges.
#![no_main]

mod common;

use dgv_core::config::Config;
use dgv_ipc::limits::MAX_INCREMENT_SAMPLES;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs"));
    match Config::from_toml_str(text, Some(dir)) {
        Ok(c) => {
            assert!(
                (1.0..=1000.0).contains(&c.daemon.rate_hz),
                "rate_hz {}",
                c.daemon.rate_hz
            );
            assert!(c.period_ns() > 0 && c.sample_period_ns() > 0);
            assert!((1..=MAX_INCREMENT_SAMPLES).contains(&c.samples_per_message()));
            assert!(c.graph.window >= 1 && c.graph.max_objects >= 1);
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
});
