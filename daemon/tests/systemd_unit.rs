//! The shipped systemd unit (`configs/systemd/dgvd.service`): dedicated user, real-time limits
//! kept, and systemd's own exposure score at most 2.0.

use std::path::PathBuf;
use std::process::Command;

fn unit() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/systemd/dgvd.service")
}

fn directive(text: &str, key: &str) -> Option<String> {
    text.lines()
        .map(str::trim)
        .find_map(|l| l.strip_prefix(key)?.strip_prefix('=').map(str::to_owned))
}

#[test]
fn the_unit_runs_as_a_dedicated_user_with_rt_priority_and_unlimited_memlock() {
    let text = std::fs::read_to_string(unit()).unwrap();
    assert_eq!(directive(&text, "User").as_deref(), Some("dgv"));
    assert_eq!(directive(&text, "Group").as_deref(), Some("dgv-clients"));
    assert_eq!(directive(&text, "SupplementaryGroups").as_deref(), Some("dgv"));
    assert_eq!(directive(&text, "LimitRTPRIO").as_deref(), Some("99"));
    assert_eq!(directive(&text, "LimitMEMLOCK").as_deref(), Some("infinity"));
    // Without these the loop's sched_setscheduler / mlockall calls would be filtered out.
    let filters: Vec<_> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("SystemCallFilter="))
        .collect();
    for call in ["sched_setscheduler", "mlockall"] {
        assert!(
            filters.iter().any(|f| f.split_whitespace().any(|c| c == call)),
            "{call} allowed"
        );
    }
}

#[test]
fn the_unit_makes_the_deployment_directory_of_the_packaged_config_for_the_clients_group() {
    let text = std::fs::read_to_string(unit()).unwrap();
    assert_eq!(directive(&text, "RuntimeDirectory").as_deref(), Some("dgv"));
    assert_eq!(directive(&text, "RuntimeDirectoryMode").as_deref(), Some("2770"));
    assert_eq!(
        directive(&text, "RuntimeDirectoryPreserve").as_deref(),
        Some("restart")
    );
    // The package's config points dgvd at that directory (tools/package/build-deb.sh).
    let script = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tools/package/build-deb.sh"),
    )
    .unwrap();
    assert!(
        script.contains(r#"s|^directory = ""|directory = "/run/dgv"|"#),
        "packaged access.directory"
    );
}

#[test]
fn the_unit_scores_at_most_2_0_in_systemd_analyze_security() {
    let output = match Command::new("systemd-analyze")
        .args(["security", "--offline=true"])
        .arg(unit())
        .output()
    {
        Ok(output) => output,
        Err(e) => {
            eprintln!("systemd-analyze not available ({e}); the score was not checked");
            return;
        }
    };
    let text = String::from_utf8_lossy(&output.stdout);
    let line = text
        .lines()
        .find(|l| l.contains("Overall exposure level"))
        .unwrap_or_else(|| panic!("no score in systemd-analyze output:\n{text}"));
    let score: f64 = line
        .split(':')
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("unparsable score line: {line}"));
    eprintln!("{line}");
    assert!(score <= 2.0, "exposure {score} > 2.0");
}
