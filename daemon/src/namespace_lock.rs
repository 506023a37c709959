//! One planner per namespace. dgvd holds an exclusive lock (`flock`) on a file named after its
//! namespace for as long as it runs; a second dgvd on the same namespace finds it held and
//! refuses to start, naming the holder's pid. The kernel drops the lock when the holder ends,
//! however it ends (SIGKILL and the OOM killer included), so a dead dgvd never blocks a restart
//! (`Restart=on-failure`), and two dgvd started at the same moment cannot both win.
//!
//! The file lives beside iceoryx2's own registry (`/tmp/iceoryx2`), which the systemd unit
//! already makes writable.
//!
//! ```
//! let ns = format!("doc-lock-{}", std::process::id());
//! let first = dgvd::namespace_lock::NamespaceLock::acquire(&ns).unwrap();
//! let second = dgvd::namespace_lock::NamespaceLock::acquire(&ns).unwrap_err();
//! assert!(second.to_string().contains(&format!("pid {}", std::process::id())));
//! drop(first);
//! assert!(dgvd::namespace_lock::NamespaceLock::acquire(&ns).is_ok());
//! ```

use std::fmt;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::PathBuf;

/// The lock of one namespace, held until dropped.
#[derive(Debug)]
pub struct NamespaceLock {
    _file: File,
    path: PathBuf,
}

/// Why a dgvd may not plan on a namespace.
#[derive(Debug)]
pub enum NamespaceLockError {
    /// Another live process holds the namespace.
    Held {
        /// The namespace.
        namespace: String,
        /// The lock file.
        path: PathBuf,
        /// The holder's pid, as it wrote it.
        holder_pid: Option<u32>,
    },
    /// The lock file cannot be opened or locked.
    Io {
        /// The lock file.
        path: PathBuf,
        /// What the file system said.
        error: std::io::Error,
    },
}

impl fmt::Display for NamespaceLockError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NamespaceLockError::Held {
                namespace,
                path,
                holder_pid,
            } => {
                write!(f, "namespace `{namespace}` already has a planner: ")?;
                match holder_pid {
                    Some(pid) => write!(f, "dgvd pid {pid}")?,
                    None => write!(f, "another process")?,
                }
                write!(
                    f,
                    " holds {}. Two planners would command the same arms: stop that one \
                     (`systemctl stop dgvd` for the service) or give this one another `daemon.namespace`",
                    path.display()
                )
            }
            NamespaceLockError::Io { path, error } => {
                write!(
                    f,
                    "cannot lock {} (one planner per namespace): {error}",
                    path.display()
                )
            }
        }
    }
}

impl std::error::Error for NamespaceLockError {}

/// The lock file of `namespace` (its `/` written as `%`) for the owner access model.
pub fn lock_path(namespace: &str) -> PathBuf {
    lock_path_in(&std::env::temp_dir().join("iceoryx2"), namespace)
}

/// The lock file of `namespace` in directory `dir` (the group access model's deployment
/// directory, where users outside the group cannot take it).
pub fn lock_path_in(dir: &std::path::Path, namespace: &str) -> PathBuf {
    dir.join(format!("dgvd-{}.lock", namespace.replace('/', "%")))
}

impl NamespaceLock {
    /// Takes the namespace, or says who has it.
    pub fn acquire(namespace: &str) -> Result<Self, NamespaceLockError> {
        Self::acquire_at(lock_path(namespace), namespace)
    }

    /// Takes the namespace with the lock file in `dir`, or says who has it.
    pub fn acquire_in(dir: &std::path::Path, namespace: &str) -> Result<Self, NamespaceLockError> {
        Self::acquire_at(lock_path_in(dir, namespace), namespace)
    }

    fn acquire_at(path: PathBuf, namespace: &str) -> Result<Self, NamespaceLockError> {
        let io = |error| NamespaceLockError::Io {
            path: path.clone(),
            error,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                return Err(NamespaceLockError::Held {
                    namespace: namespace.to_owned(),
                    path,
                    holder_pid: text.trim().parse().ok(),
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(Self { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}
