//! Recordings survive their recorder: a file that lost its end is read up to its last complete
//! chunk (never a torn record, never a panic), `dgv record --recover` makes it whole, and a
//! `dgv record` process killed with SIGKILL mid-stream loses at most its last second.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use dgv_ipc::{JointState, Topic};
use dgv_recording::{Recorder, Recording, FLUSH_INTERVAL_NS};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("dgv-crash-{}-{name}.mcap", std::process::id()))
}

/// Joint states 100 ms apart over 3.5 s of log time (so the recorder closes a few chunks),
/// with start metadata and an outcome.
fn small_recording(path: &Path) -> Vec<JointState> {
    let start = BTreeMap::from([("task".to_string(), "TwoArmLift".to_string())]);
    let mut r = Recorder::create(path, &start).unwrap();
    let mut sent = Vec::new();
    for k in 0..36u64 {
        let mut js = JointState::zeroed();
        js.sequence = k + 1;
        js.timestamp_ns = k * 100_000_000;
        js.position_rad[3] = -2.0 + k as f64 * 0.01;
        r.write(Topic::JointState, &js, 1_000 + k * 100_000_000).unwrap();
        sent.push(js);
    }
    r.finish(BTreeMap::from([("success".to_string(), "true".to_string())]))
        .unwrap();
    sent
}

fn sequences(rec: &Recording) -> Vec<u64> {
    rec.decoded::<JointState>(Topic::JointState)
        .iter()
        .map(|(_, js)| js.sequence)
        .collect()
}

#[test]
fn a_file_cut_at_any_byte_is_salvaged_up_to_a_complete_chunk_or_refused_never_a_panic() {
    let path = temp("every-offset");
    let sent = small_recording(&path);
    let bytes = std::fs::read(&path).unwrap();
    let whole = Recording::from_bytes(&bytes).unwrap();
    assert!(whole.truncated.is_none());
    assert_eq!(sequences(&whole), (1..=36).collect::<Vec<_>>());
    assert_eq!(whole.metadata["task"], "TwoArmLift");
    assert_eq!(whole.metadata["success"], "true");

    let mut salvaged_before = 0;
    let mut refused = 0;
    for cut in 0..bytes.len() {
        match Recording::from_bytes(&bytes[..cut]) {
            Err(e) => {
                refused += 1;
                assert!(!e.to_string().is_empty());
            }
            Ok(rec) => {
                let t = rec.truncated.expect("a cut file is reported truncated");
                assert_eq!(t.file_bytes, cut as u64);
                // A prefix of what was written, each message whole.
                let got = rec.decoded::<JointState>(Topic::JointState);
                assert_eq!(got.len(), rec.messages.len());
                for (i, (_, js)) in got.iter().enumerate() {
                    assert_eq!(js.sequence, sent[i].sequence, "cut at {cut}");
                    assert_eq!(js.position_rad, sent[i].position_rad, "cut at {cut}");
                }
                assert!(
                    got.len() >= salvaged_before,
                    "cut at {cut}: salvaged less than a shorter cut"
                );
                salvaged_before = got.len();
                if !got.is_empty() {
                    // Written before the first message.
                    assert_eq!(
                        rec.metadata.get("task").map(String::as_str),
                        Some("TwoArmLift"),
                        "cut at {cut}"
                    );
                }
            }
        }
    }
    // Chunks close every second of log time: all but the last second survives a cut just
    // before the summary.
    assert!(salvaged_before >= 36 - (FLUSH_INTERVAL_NS / 100_000_000) as usize - 1);
    assert!(
        refused < 100,
        "only a cut inside the header is refused ({refused})"
    );
    let _ = std::fs::remove_file(path);
}

#[test]
fn recover_rewrites_a_truncated_file_complete_with_the_same_messages() {
    let path = temp("recover-in");
    small_recording(&path);
    let bytes = std::fs::read(&path).unwrap();
    let cut = temp("recover-cut");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let salvaged = Recording::open(&cut).unwrap();
    assert!(salvaged.truncated.is_some());
    assert!(!salvaged.messages.is_empty());

    let out = temp("recover-out");
    let stderr = recover(&cut, &out);
    assert!(
        stderr.contains("truncated") && stderr.contains("salvaged"),
        "{stderr}"
    );
    let recovered = Recording::open(&out).unwrap();
    assert!(recovered.truncated.is_none());
    assert_eq!(recovered.metadata, salvaged.metadata);
    assert_eq!(recovered.messages.len(), salvaged.messages.len());
    for (a, b) in recovered.messages.iter().zip(&salvaged.messages) {
        assert_eq!(
            (a.topic, a.log_time_ns, a.publish_time_ns),
            (b.topic, b.log_time_ns, b.publish_time_ns)
        );
        assert_eq!(a.data, b.data);
    }
    for p in [path, cut, out] {
        let _ = std::fs::remove_file(p);
    }
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn dgv(args: &[&str]) -> Killed {
    Killed(
        Command::new(env!("CARGO_BIN_EXE_dgv"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

/// `dgv pub joint_state --generate --rate 100` on `namespace`, publishing (after 0.5 s).
fn joint_states_at_100_hz(namespace: &str) -> Killed {
    let publisher = dgv(&[
        "-n",
        namespace,
        "pub",
        "joint_state",
        "--generate",
        "--rate",
        "100",
    ]);
    std::thread::sleep(Duration::from_millis(500));
    publisher
}

/// `dgv record --recover input output`, which must succeed; its stderr.
fn recover(input: &Path, output: &Path) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_dgv"))
        .args(["record", "--recover"])
        .arg(input)
        .arg(output)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{stderr}");
    stderr
}

#[test]
fn a_recorder_killed_with_sigkill_loses_at_most_its_last_second() {
    let namespace = format!("crash{}", std::process::id());
    let path = temp("killed");
    let _publisher = joint_states_at_100_hz(&namespace);
    let mut recorder = dgv(&[
        "-n",
        &namespace,
        "record",
        "--out",
        path.to_str().unwrap(),
        "--meta",
        "seed=7",
    ]);
    std::thread::sleep(Duration::from_millis(4_300));
    recorder.0.kill().unwrap(); // SIGKILL
    recorder.0.wait().unwrap();

    let rec = Recording::open(&path).unwrap();
    let t = rec.truncated.expect("a killed recorder leaves no end");
    assert_eq!(rec.metadata["seed"], "7", "start metadata survives");
    // About 4.3 s of 100 Hz joint states were recorded; all but the chunk in progress (≤ 1 s
    // of log time) survive.
    let states = rec.decoded::<JointState>(Topic::JointState);
    assert!(t.salvaged_span_ns >= 2_800_000_000, "{t}");
    assert!(states.len() >= 280, "{} joint states salvaged: {t}", states.len());
    for pair in states.windows(2) {
        assert_eq!(
            pair[1].1.sequence,
            pair[0].1.sequence + 1,
            "no message lost inside the salvaged part"
        );
    }

    // The command-line readers say it was truncated and read it.
    let report = Command::new(env!("CARGO_BIN_EXE_dgv"))
        .arg("check-recording")
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&report.stderr);
    assert!(stderr.contains("truncated"), "{stderr}");
    let out = temp("killed-recovered");
    recover(&path, &out);
    let recovered = Recording::open(&out).unwrap();
    assert!(recovered.truncated.is_none());
    assert_eq!(recovered.messages.len(), rec.messages.len());
    for p in [path, out] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn sigint_still_finishes_the_file() {
    let namespace = format!("crashint{}", std::process::id());
    let path = temp("sigint");
    let _publisher = joint_states_at_100_hz(&namespace);
    let recorder = dgv(&["-n", &namespace, "record", "--out", path.to_str().unwrap()]);
    std::thread::sleep(Duration::from_millis(1_500));
    let pid = recorder.0.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let mut recorder = recorder;
    let status = recorder.0.wait().unwrap();
    assert!(status.success());
    let rec = Recording::open(&path).unwrap();
    assert!(rec.truncated.is_none());
    assert!(rec.decoded::<JointState>(Topic::JointState).len() >= 50);
    let _ = std::fs::remove_file(path);
}
