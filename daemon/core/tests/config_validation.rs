//! Every class of bad config value is refused with a message naming the key and the range.

use dgv_core::config::{Config, ConfigError};

fn error_of(text: &str) -> String {
    Config::from_toml_str(text, None).expect_err(text).to_string()
}

#[test]
fn the_embedded_default_is_valid_and_complete() {
    let c = Config::embedded_default().unwrap();
    assert_eq!(c.daemon.namespace, "dgv");
    assert_eq!(c.samples_per_message(), 100);
    assert_eq!(c.period_ns(), 50_000_000);
    assert!(c.model.path.is_none());
}

#[test]
fn out_of_range_values_name_the_key_and_the_allowed_range() {
    for (text, expected) in [
        ("[daemon]\nrate_hz = 1001.0", "`daemon.rate_hz` = 1001 is out of range: allowed 1..=1000 (Hz)"),
        ("[daemon]\nrate_hz = 0", "`daemon.rate_hz` = 0 is out of range"),
        ("[inputs]\njoint_state_max_age_ms = 0.0", "`inputs.joint_state_max_age_ms` = 0 is out of range: allowed 1..=10000 (ms)"),
        ("[inputs]\npriors_max_age_ms = 900.0\npriors_hold_after_ms = 800.0", "`inputs.priors_hold_after_ms` = 800 is out of range: allowed inputs.priors_max_age_ms (900)..=600000 (ms)"),
        ("[graph]\nwindow = 0", "`graph.window` = 0 is out of range: allowed 1..=64"),
        ("[graph]\nmax_objects = 65", "`graph.max_objects` = 65 is out of range: allowed 1..=64"),
        ("[graph]\nperturbation_threshold = -1.0", "`graph.perturbation_threshold`"),
        ("[graph]\noperating_distance_m = 9.0", "`graph.operating_distance_m` = 9 is out of range: allowed 0.001..=5 (m)"),
        ("[output]\nsample_rate_hz = 10.0", "`output.sample_rate_hz` = 10 is out of range: allowed daemon.rate_hz (20)..=10000 (Hz)"),
        ("[output]\ncoverage_periods = 3.0\n[daemon]\nrate_hz = 10.0", "`output.coverage_periods` = 3 is out of range: allowed 1..=2.000 at this rate"),
        ("[safety]\ncollision_margin_m = 1.0", "`safety.collision_margin_m` = 1 is out of range: allowed 0..=0.5 (m)"),
        ("[safety]\ninter_arm_margin_m = 0.6", "`safety.inter_arm_margin_m` = 0.6 is out of range: allowed 0..=0.5 (m)"),
        ("[safety]\nself_collision_margin_m = -0.01", "`safety.self_collision_margin_m` = -0.01 is out of range: allowed 0..=0.5 (m)"),
        ("[model]\nensemble_chunks = 0", "`model.ensemble_chunks` = 0 is out of range: allowed 1..=64 (chunks; at most the model's horizon)"),
        ("[model]\nensemble_decay = -0.5", "`model.ensemble_decay` = -0.5 is out of range: allowed 0..=10 (per cycle of age)"),
        ("[realtime]\npriority = 100", "`realtime.priority` = 100 is out of range: allowed 0..=99"),
        ("[realtime]\ncpu_affinity = [0, 5000]", "`realtime.cpu_affinity[1]` = 5000 is out of range"),
        ("[realtime]\ncpu_dma_latency_us = -2", "`realtime.cpu_dma_latency_us` = -2 is out of range: allowed -1..=1000000"),
        ("[daemon]\nnamespace = \"a b\"", "`daemon.namespace` = \"a b\" is out of range: allowed 1..=64 characters"),
        ("[access]\ndirectory = \"run/dgv\"", "`access.directory` = \"run/dgv\" is out of range: allowed an absolute path, or \"\" for owner-only access"),
    ] {
        let message = error_of(text);
        assert!(message.contains(expected), "{text}\n  gave: {message}\n  want: {expected}");
    }
}

#[test]
fn unknown_keys_are_refused_with_their_full_path_and_the_allowed_keys() {
    let message = error_of("[realtime]\npriorty = 3");
    assert!(
        message.contains("unknown config key `realtime.priorty`"),
        "{message}"
    );
    assert!(message.contains("priority"), "{message}");
    let message = error_of("[dameon]\nrate_hz = 3.0");
    assert!(message.contains("unknown config key `dameon`"), "{message}");
}

#[test]
fn values_of_the_wrong_type_are_refused_naming_the_expected_type() {
    assert_eq!(
        error_of("[daemon]\nrate_hz = \"fast\""),
        "config key `daemon.rate_hz` must be a number"
    );
    assert_eq!(
        error_of("[realtime]\nlock_memory = 1"),
        "config key `realtime.lock_memory` must be a boolean"
    );
    assert_eq!(error_of("daemon = 3"), "config key `daemon` must be a table");
    // An integer where a float is expected is fine.
    assert_eq!(
        Config::from_toml_str("[daemon]\nrate_hz = 10", None)
            .unwrap()
            .daemon
            .rate_hz,
        10.0
    );
}

#[test]
fn missing_files_are_refused_with_the_resolved_path() {
    let err = Config::from_toml_str(
        "[model]\npath = \"no/such/model.safetensors\"",
        Some(std::path::Path::new("/etc/dgv")),
    )
    .unwrap_err();
    assert_eq!(
        err,
        ConfigError::MissingFile {
            key: "model.path".into(),
            path: "/etc/dgv/no/such/model.safetensors".into()
        }
    );
    assert!(error_of("[robot]\nurdf = \"/nonexistent.urdf\"")
        .contains("`robot.urdf`: file /nonexistent.urdf does not exist"));
}

#[test]
fn malformed_toml_is_refused_with_its_position() {
    let message = error_of("[daemon\nrate_hz = 3");
    assert!(message.starts_with("config is not valid TOML"), "{message}");
    assert!(message.contains("line 1"), "{message}");
}
