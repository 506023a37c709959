//! dgvd holds `/dev/cpu_dma_latency` open at `realtime.cpu_dma_latency_us` while it runs, as
//! cyclictest does, and warns (and runs on) where it may not.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn config(name: &str, latency_us: i32) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dgv-cpu-latency-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dgvd.toml");
    let urdf = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/robots/dual_panda.urdf");
    std::fs::write(
        &path,
        format!(
            "[daemon]\nnamespace = \"cpulat{}{name}\"\n[robot]\nurdf = \"{}\"\n[realtime]\nlock_memory = false\npriority = 0\ncpu_dma_latency_us = {latency_us}\n",
            std::process::id(),
            urdf.display()
        ),
    )
    .unwrap();
    path
}

/// Whether process `pid` has `/dev/cpu_dma_latency` open, polled for up to 5 s.
fn holds_device(pid: u32) -> bool {
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end {
        let open = std::fs::read_dir(format!("/proc/{pid}/fd"))
            .into_iter()
            .flatten()
            .flatten()
            .any(|fd| {
                std::fs::read_link(fd.path())
                    .is_ok_and(|target| target == std::path::Path::new("/dev/cpu_dma_latency"))
            });
        if open {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

fn may_write_device() -> bool {
    std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .is_ok()
}

#[test]
fn dgvd_holds_the_cpu_latency_device_while_it_runs_or_warns_where_it_may_not() {
    let dgvd = Command::new(env!("CARGO_BIN_EXE_dgvd"))
        .arg("--config")
        .arg(config("hold", 0))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let held = holds_device(dgvd.id());
    // SIGTERM: a clean stop, then its stderr.
    unsafe { libc::kill(dgvd.id() as i32, libc::SIGTERM) };
    let out = dgvd.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    if may_write_device() {
        assert!(held, "dgvd did not hold /dev/cpu_dma_latency: {stderr}");
        assert!(
            stderr.contains("holding /dev/cpu_dma_latency at 0 µs"),
            "{stderr}"
        );
    } else {
        assert!(!held);
        assert!(
            stderr.contains("warning: realtime.cpu_dma_latency_us: cannot hold /dev/cpu_dma_latency at 0 µs"),
            "{stderr}"
        );
    }
}

#[test]
fn dgvd_leaves_the_cpu_latency_alone_at_minus_one() {
    let dgvd = Command::new(env!("CARGO_BIN_EXE_dgvd"))
        .arg("--config")
        .arg(config("off", -1))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let open = std::fs::read_dir(format!("/proc/{}/fd", dgvd.id()))
        .unwrap()
        .flatten()
        .any(|fd| {
            std::fs::read_link(fd.path()).is_ok_and(|t| t == std::path::Path::new("/dev/cpu_dma_latency"))
        });
    unsafe { libc::kill(dgvd.id() as i32, libc::SIGTERM) };
    let out = dgvd.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!open && !stderr.contains("cpu_dma_latency"), "{stderr}");
}
