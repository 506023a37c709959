//! The group access model with real users and real processes (`dgv_ipc::access`): dgvd runs as
//! a service user, an arm driver in the clients group exchanges messages with it, and a third
//! user outside the group can neither read nor publish nor touch dgvd's files, while dgvd
//! keeps running. Needs root (to create the three throw-away users); skips otherwise.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const GROUP: &str = "dgv-test-clients";
const SVC: &str = "dgv-test-svc";
const DRIVER: &str = "dgv-test-driver";
const OTHER: &str = "dgv-test-other";

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(program: &str, args: &[&str]) -> Output {
    Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{program}: {e}"))
}

/// The throw-away group and users, removed when dropped (also when the test fails).
struct Users;

impl Users {
    fn create() -> Self {
        // Leftovers of an interrupted run go first.
        Self::remove();
        let users = Users;
        assert!(run("groupadd", &[GROUP]).status.success(), "groupadd {GROUP}");
        for (user, groups) in [(SVC, Some(GROUP)), (DRIVER, Some(GROUP)), (OTHER, None)] {
            let mut args = vec![
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                "--user-group",
            ];
            if let Some(g) = groups {
                args.extend(["--groups", g]);
            }
            args.push(user);
            let out = run("useradd", &args);
            assert!(
                out.status.success(),
                "useradd {user}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        users
    }

    fn remove() {
        for user in [SVC, DRIVER, OTHER] {
            let _ = run("userdel", &[user]);
        }
        let _ = run("groupdel", &[GROUP]);
    }
}

impl Drop for Users {
    fn drop(&mut self) {
        Self::remove();
    }
}

/// uid, primary gid of a user.
fn ids(user: &str) -> (u32, u32) {
    let id = |flag: &str| -> u32 {
        let out = run("id", &[flag, user]);
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse()
            .expect("numeric id")
    };
    (id("-u"), id("-g"))
}

fn group_id(group: &str) -> u32 {
    let out = run("getent", &["group", group]);
    String::from_utf8_lossy(&out.stdout)
        .split(':')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap()
}

/// A command that runs as `user` with its groups from /etc/group, as a login would give them.
fn as_user(user: &'static str, program: &Path) -> Command {
    let (uid, gid) = ids(user);
    let name = std::ffi::CString::new(user).unwrap();
    let mut command = Command::new(program);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        command.pre_exec(move || {
            if libc::initgroups(name.as_ptr(), gid) != 0 || libc::setgid(gid) != 0 || libc::setuid(uid) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn bin(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_dgv")).with_file_name(name)
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Every file dgvd and the driver created under the deployment directory: its group, mode and
/// owner.
fn files_under(dir: &Path, found: &mut Vec<(PathBuf, u32, u32, u32)>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let meta = entry.metadata().unwrap();
        if meta.is_dir() {
            files_under(&entry.path(), found);
        } else {
            found.push((entry.path(), meta.uid(), meta.gid(), meta.mode() & 0o7777));
        }
    }
}

/// Files in /dev/shm owned by one of `uids`.
fn shm_files_of(uids: &[u32]) -> Vec<PathBuf> {
    std::fs::read_dir("/dev/shm")
        .map(|entries| {
            entries
                .flatten()
                .filter(|e| e.metadata().is_ok_and(|m| uids.contains(&m.uid())))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_driver_in_the_clients_group_talks_to_dgvd_and_a_user_outside_it_cannot() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: the access-model test creates throw-away users and needs root");
        return;
    }
    if Command::new("useradd").arg("--help").output().is_err() {
        eprintln!("SKIPPED: useradd is not installed (apt-get install passwd)");
        return;
    }
    let _users = Users::create();
    let clients = group_id(GROUP);
    let (svc_uid, _) = ids(SVC);
    let (driver_uid, _) = ids(DRIVER);

    // The deployment directory as the unit's RuntimeDirectory= makes it: 2770 svc:clients,
    // under a directory every user can search (as /run is).
    let base = std::env::temp_dir().join(format!("dgv-access-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o755)).unwrap();
    let dir = base.join("run");
    std::fs::create_dir(&dir).unwrap();
    std::os::unix::fs::chown(&dir, Some(svc_uid), Some(clients)).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o2770)).unwrap();
    let ns = format!("access{}", std::process::id());
    let config = base.join("dgvd.toml");
    std::fs::write(
        &config,
        format!(
            "[daemon]\nnamespace = \"{ns}\"\nrate_hz = 20.0\n[robot]\nurdf = \"{}\"\n\
             [realtime]\nlock_memory = false\npriority = 0\ncpu_dma_latency_us = -1\n\
             [access]\ndirectory = \"{}\"\n",
            repo()
                .join("configs/robots/dual_panda.urdf")
                .canonicalize()
                .unwrap()
                .display(),
            dir.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&config, std::fs::Permissions::from_mode(0o644)).unwrap();
    let shm_before = shm_files_of(&[svc_uid, driver_uid]);

    let dgvd_log = base.join("dgvd.log");
    let mut dgvd = Killed(
        as_user(SVC, &bin("dgvd"))
            .arg("--config")
            .arg(&config)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&dgvd_log).unwrap())
            .spawn()
            .expect("dgvd built next to dgv (cargo build --release)"),
    );
    let dgv_as = |user: &'static str, args: &[&str]| {
        let mut c = as_user(user, &bin("dgv"));
        c.args(["--access-dir", dir.to_str().unwrap(), "-n", &ns])
            .args(args);
        c
    };
    let started = Instant::now();
    while !dir.join(format!("dgvd-{ns}.lock")).exists() && started.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        dgvd.0.try_wait().unwrap().is_none(),
        "dgvd runs as {SVC}: {}",
        std::fs::read_to_string(&dgvd_log).unwrap_or_default()
    );

    // The driver: publishes joint states and receives dgvd's increments.
    let _driver = Killed(
        dgv_as(DRIVER, &["pub", "joint_state", "--generate", "--rate", "100"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let increments = dgv_as(
        DRIVER,
        &["echo", "action_increments", "--count", "3", "--timeout-s", "15"],
    )
    .output()
    .unwrap();
    assert!(
        increments.status.success(),
        "the driver receives increments: {}",
        text(&increments)
    );
    assert_eq!(String::from_utf8_lossy(&increments.stdout).lines().count(), 3);
    let diagnostics = dgv_as(
        DRIVER,
        &["echo", "diagnostics", "--count", "1", "--timeout-s", "15"],
    )
    .output()
    .unwrap();
    let line = String::from_utf8_lossy(&diagnostics.stdout).to_string();
    let accepted: u64 = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("joint_states="))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("joint_states= in the diagnostics: {}", text(&diagnostics)));
    assert!(accepted > 0, "dgvd accepted the driver's joint states: {line}");

    // Every file is under the directory, shared with the clients group, closed to others.
    let mut files = Vec::new();
    files_under(&dir, &mut files);
    assert!(
        files.len() > 10,
        "iceoryx2's files live in the deployment directory: {files:?}"
    );
    for (path, uid, gid, mode) in &files {
        if path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("dgvd-"))
        {
            continue; // dgvd's own namespace lock
        }
        assert!(
            *uid == svc_uid || *uid == driver_uid,
            "{} owned by {uid}",
            path.display()
        );
        assert_eq!(*gid, clients, "{} has the clients group", path.display());
        assert_eq!(
            mode & 0o007,
            0,
            "{} ({mode:o}) is closed to others",
            path.display()
        );
        assert_eq!(
            mode & 0o040,
            0o040,
            "{} ({mode:o}) is readable by the group",
            path.display()
        );
    }
    let shm_after = shm_files_of(&[svc_uid, driver_uid]);
    assert_eq!(shm_before, shm_after, "nothing of theirs in /dev/shm");

    // The other user: cannot receive, publish, list, read, create or delete.
    let refused = dgv_as(
        OTHER,
        &["echo", "action_increments", "--count", "1", "--timeout-s", "3"],
    )
    .output()
    .unwrap();
    assert!(!refused.status.success(), "the other user receives nothing");
    let msg = text(&refused);
    assert!(
        msg.contains("access.directory") && msg.contains("group"),
        "a clear error: {msg}"
    );
    let refused = dgv_as(
        OTHER,
        &[
            "pub",
            "joint_state",
            "--generate",
            "--rate",
            "100",
            "--count",
            "10",
        ],
    )
    .output()
    .unwrap();
    assert!(
        !refused.status.success(),
        "the other user publishes nothing: {}",
        text(&refused)
    );
    // Bypassing dgv's own check: the kernel refuses every path under the directory.
    // One of dgvd's own files (the short-lived clients' files went with them).
    let data_file = &files
        .iter()
        .find(|(p, uid, ..)| {
            *uid == svc_uid && p.parent() == Some(dir.as_path()) && !p.ends_with(format!("dgvd-{ns}.lock"))
        })
        .expect("a file of dgvd's in the directory")
        .0;
    let sh = Path::new("/bin/sh");
    for (what, script) in [
        ("list the directory", format!("ls {}", dir.display())),
        (
            "read a shared file",
            format!("cat {} > /dev/null", data_file.display()),
        ),
        (
            "write a shared file",
            format!("echo x >> {}", data_file.display()),
        ),
        ("delete a shared file", format!("rm -f {}", data_file.display())),
        (
            "create a service file",
            format!("touch {}/services/intruder", dir.display()),
        ),
    ] {
        let out = as_user(OTHER, sh).args(["-c", &script]).output().unwrap();
        assert!(!out.status.success(), "the other user cannot {what}");
        assert!(text(&out).contains("Permission denied"), "{what}: {}", text(&out));
    }
    assert!(data_file.exists(), "the shared file is still there");
    // dgvd kept running through all of it, and still serves the driver.
    assert!(dgvd.0.try_wait().unwrap().is_none(), "dgvd keeps running");
    let again = dgv_as(
        DRIVER,
        &["echo", "action_increments", "--count", "2", "--timeout-s", "15"],
    )
    .output()
    .unwrap();
    assert!(
        again.status.success(),
        "the driver is still served: {}",
        text(&again)
    );
    drop(dgvd);
    let _ = std::fs::remove_dir_all(&base);
}
