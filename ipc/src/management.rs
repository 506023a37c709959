//! iceoryx2's global management segment: one small shared-memory file per iceoryx2 prefix
//! (`/dev/shm/<prefix>…_node.<version>.global_mgmt`, a node counter) that iceoryx2 0.10 creates
//! readable and writable by every local user. A user who truncates it makes every later node
//! creation on the machine wait for it forever — dgvd's restart and every client's start hang
//! without a word. [`check_global_management_segment`] runs before a node is created: a damaged
//! segment the process may remove is removed (iceoryx2 then creates a fresh one), one it may
//! not is a [`ManagementSegmentError`] that names the file, instead of a hang.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("dgv-mgmt-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let segment = dir.join("iox2_0123_node.0_10_0.global_mgmt");
//! std::fs::write(&segment, b"").unwrap(); // truncated, and not just being created:
//! let a_minute_ago = std::time::SystemTime::now() - std::time::Duration::from_secs(60);
//! std::fs::File::options().write(true).open(&segment).unwrap().set_modified(a_minute_ago).unwrap();
//! let repaired = dgv_ipc::check_global_management_in(&dir, "iox2_").unwrap();
//! assert_eq!(repaired, vec![segment.clone()]);
//! assert!(!segment.exists());
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Size of a healthy segment in iceoryx2 0.10 (bytes).
pub const GLOBAL_MANAGEMENT_SEGMENT_BYTES: u64 = 16;
/// A segment younger than this may still be being created by another process: left alone.
const CREATION_GRACE: Duration = Duration::from_secs(1);

/// A damaged global management segment this process may not remove.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ManagementSegmentError {
    /// The segment.
    pub path: PathBuf,
    /// Its size (bytes).
    pub size: u64,
    /// Its owner's uid.
    pub owner_uid: u32,
}

impl fmt::Display for ManagementSegmentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "iceoryx2's global management segment {} is {} bytes instead of {} (owner uid {}), \
             so every new iceoryx2 node would wait for it forever; it is world-writable in \
             iceoryx2 0.10 and someone damaged it. Remove it as its owner or as root \
             (rm {}) and start again",
            self.path.display(),
            self.size,
            GLOBAL_MANAGEMENT_SEGMENT_BYTES,
            self.owner_uid,
            self.path.display()
        )
    }
}

impl std::error::Error for ManagementSegmentError {}

/// [`check_global_management_in`] for `/dev/shm` and iceoryx2's configured prefix.
pub fn check_global_management_segment() -> Result<Vec<PathBuf>, ManagementSegmentError> {
    let prefix = iceoryx2::config::Config::global_config()
        .global
        .prefix
        .to_string();
    check_global_management_in(Path::new("/dev/shm"), &prefix)
}

/// Checks every global management segment in `dir` whose name starts with `prefix`: one whose
/// size is not [`GLOBAL_MANAGEMENT_SEGMENT_BYTES`] (and that is not being created right now)
/// is removed if this process may, else it is the error. Returns the segments removed.
pub fn check_global_management_in(dir: &Path, prefix: &str) -> Result<Vec<PathBuf>, ManagementSegmentError> {
    use std::os::unix::fs::MetadataExt;
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(removed);
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !name.starts_with(prefix) || !name.ends_with(".global_mgmt") {
            continue;
        }
        let path = entry.path();
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        let settled = meta
            .modified()
            .ok()
            .and_then(|m| SystemTime::now().duration_since(m).ok())
            .is_none_or(|age| age >= CREATION_GRACE);
        if meta.len() == GLOBAL_MANAGEMENT_SEGMENT_BYTES || !settled {
            continue;
        }
        match std::fs::remove_file(&path) {
            Ok(()) => removed.push(path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(_) => {
                return Err(ManagementSegmentError {
                    path,
                    size: meta.len(),
                    owner_uid: meta.uid(),
                })
            }
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dgv-mgmt-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn age(path: &Path) {
        let old = SystemTime::now() - Duration::from_secs(5);
        std::fs::File::options()
            .write(true)
            .open(path)
            .unwrap()
            .set_modified(old)
            .unwrap();
    }

    #[test]
    fn a_healthy_segment_and_other_files_are_left_alone() {
        let dir = scratch("healthy");
        let healthy = dir.join("iox2_aa_node.0_10_0.global_mgmt");
        let other_prefix = dir.join("xyz_aa_node.0_10_0.global_mgmt");
        let other_file = dir.join("iox2_aa_1234.data");
        std::fs::write(&healthy, [0u8; 16]).unwrap();
        std::fs::write(&other_prefix, b"").unwrap();
        std::fs::write(&other_file, b"").unwrap();
        for p in [&healthy, &other_prefix, &other_file] {
            age(p);
        }
        assert_eq!(
            check_global_management_in(&dir, "iox2_").unwrap(),
            Vec::<PathBuf>::new()
        );
        assert!(healthy.exists() && other_prefix.exists() && other_file.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_truncated_segment_is_removed_once_it_is_not_being_created() {
        let dir = scratch("truncated");
        let segment = dir.join("iox2_bb_node.0_10_0.global_mgmt");
        std::fs::write(&segment, b"").unwrap();
        // Just created: another process may be initializing it.
        assert!(check_global_management_in(&dir, "iox2_").unwrap().is_empty());
        age(&segment);
        assert_eq!(
            check_global_management_in(&dir, "iox2_").unwrap(),
            vec![segment.clone()]
        );
        assert!(!segment.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_real_segment_has_the_size_the_check_expects() {
        use iceoryx2::prelude::*;
        let _node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let prefix = iceoryx2::config::Config::global_config()
            .global
            .prefix
            .to_string();
        let sizes: Vec<u64> = std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .filter(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.starts_with(&prefix) && n.ends_with(".global_mgmt")
            })
            .map(|e| e.metadata().unwrap().len())
            .collect();
        assert!(
            !sizes.is_empty(),
            "no global management segment after creating a node"
        );
        assert!(sizes.contains(&GLOBAL_MANAGEMENT_SEGMENT_BYTES), "{sizes:?}");
    }
}
