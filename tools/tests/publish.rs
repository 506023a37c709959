//! `dgv pub` as a user runs it: a JSON-lines file that goes wrong part way names the line.

use std::process::Command;

#[test]
fn a_bad_line_stops_dgv_pub_with_its_line_number() {
    let dir = std::env::temp_dir().join(format!("dgv-pub-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("states.jsonl");
    let home = "[0, -0.785, 0, -2.356, 0, 1.571, 0.785, 0, -0.785, 0, -2.356, 0, 1.571, 0.785]";
    std::fs::write(
        &file,
        format!("# two good states, then one with 2 of 14 joints\n{{\"position_rad\": {home}}}\n\n{{\"position_rad\": {home}}}\n{{\"position_rad\": [0, 1]}}\n"),
    )
    .unwrap();
    let ns = format!("dgv_pub_test_{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_dgv"))
        .args([
            "-n",
            &ns,
            "pub",
            "joint_state",
            "--rate",
            "1000",
            "--linger-ms",
            "0",
            "--file",
        ])
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("line 5:"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
