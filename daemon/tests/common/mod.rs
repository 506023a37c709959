//! `dgvd` as a child process, shared by the integration tests that start one.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

/// Writes `body` as `dgvd.toml` into a directory of its own for this test process and `name`.
pub fn write_config(name: &str, body: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dgv-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dgvd.toml");
    std::fs::write(&path, body).unwrap();
    path
}

/// Starts the dgvd binary of this build on `config`, its stderr piped.
pub fn spawn_dgvd(config: &PathBuf) -> Child {
    Command::new(env!("CARGO_BIN_EXE_dgvd"))
        .arg("--config")
        .arg(config)
        .stderr(Stdio::piped())
        .spawn()
        .expect("dgvd starts")
}

/// SIGTERM: dgvd finishes its cycle, publishes a final hold and must exit 0. Its stderr.
pub fn terminate(dgvd: &mut Child) -> String {
    // SAFETY: plain syscall on our child's pid.
    unsafe { libc::kill(dgvd.id() as i32, libc::SIGTERM) };
    let status = dgvd.wait().unwrap();
    let mut stderr = String::new();
    dgvd.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    assert!(status.success(), "dgvd exit {status:?}: {stderr}");
    stderr
}
