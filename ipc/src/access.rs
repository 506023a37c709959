//! The group access model: who may talk to `dgvd`.
//!
//! iceoryx2 0.10's inter-process service type ([`iceoryx2::prelude::ipc::Service`]) creates
//! every file owner-only (`0600`, `0400` for the static configs) under `/dev/shm` and
//! `/tmp/iceoryx2`, whatever the umask, and its only switch (`dev_permissions`) opens them all
//! to every user. Two processes of different users cannot share a service there.
//!
//! [`GroupService`] is a second iceoryx2 service type with the same algorithms and a different
//! place and mode for its files:
//!
//! - every file of every concept (service configs, dynamic configs, data segments,
//!   connections, node details and monitors, the global management segment) lives under one
//!   **deployment directory** (`access.directory` in dgvd's config, for example `/run/dgv`,
//!   mode `2770`, owner `dgv`, group `dgv-clients`), never in `/dev/shm`;
//! - each file is made read-write for the directory's group as soon as it is created
//!   (`0660`, `0440` for static configs), and given that group.
//!
//! The kernel then enforces the boundary at the directory: a member of the group (and root)
//! can open the files; every other user cannot even resolve a path under it, so it can neither
//! read increments, publish inputs, create or delete services, nor damage the management
//! segment. [`prepare_directory`] checks the directory (group-owned, no access for others)
//! and creates the `services/` and `nodes/` subdirectories with the same group before a node
//! is created, because iceoryx2 would create them without group write access.
//!
//! Events (iceoryx2's notifier/listener) are not used by dgv; their sockets stay owner-only.
//!
//! ```no_run
//! use dgv_ipc::access::{self, GroupService};
//! use iceoryx2::prelude::*;
//!
//! let dir = std::path::Path::new("/run/dgv");
//! access::prepare_directory(dir).expect("deployment directory");
//! let node = NodeBuilder::new()
//!     .config(&access::iceoryx2_config(dir).unwrap())
//!     .create::<GroupService>()
//!     .unwrap();
//! # let _ = node;
//! ```

use core::fmt;
use core::fmt::Debug;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::time::Duration;
use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path as StdPath, PathBuf};

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2_bb_container::semantic_string::SemanticString;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_bb_memory::bump_allocator::BumpAllocator as MemoryBumpAllocator;
use iceoryx2_bb_posix::file::AccessMode;
use iceoryx2_cal::dynamic_storage::{
    self, DynamicStorage, DynamicStorageBuilder, DynamicStorageCreateError, DynamicStorageOpenError,
    DynamicStorageOpenOrCreateError,
};
use iceoryx2_cal::event::trigger::unix_datagram_socket::GenericUnixDatagramSocketTrigger;
use iceoryx2_cal::event::trigger::State as EventTriggerState;
use iceoryx2_cal::monitoring::{
    self, Monitoring, MonitoringBuilder, MonitoringCreateCleanerError, MonitoringCreateMonitorError,
    MonitoringCreateTokenError,
};
use iceoryx2_cal::named_concept::{
    FileName, FilePath, NamedConcept, NamedConceptBuilder, NamedConceptConfiguration,
    NamedConceptDoesExistError, NamedConceptListError, NamedConceptMgmt, NamedConceptPathHintRemoveError,
    NamedConceptRemoveError, Path,
};
use iceoryx2_cal::shared_memory::common::details::{AllocatorDetails, Memory};
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::static_storage::{
    self, StaticStorage, StaticStorageBuilder, StaticStorageCreateError, StaticStorageLocked,
    StaticStorageOpenError, StaticStorageReadError, StaticStorageUnlockError, StaticStorageView,
};
use iceoryx2_cal::zero_copy_connection::common::details::{Connection, SharedManagementData};

/// Mode of a shared file once it is initialized: read-write for the owner and the group.
const SHARED_MODE: u32 = 0o660;
/// Mode of a static (write-once) file: read-only for the owner and the group.
const STATIC_MODE: u32 = 0o440;
/// Mode of the subdirectories [`prepare_directory`] creates: owner and group rwx (plus the
/// setgid bit they inherit from a setgid deployment directory).
const SUBDIRECTORY_MODE: u32 = 0o770;

/// Gives every file whose path starts with `path` (a concept's file and the files it keeps
/// beside it, such as a monitor's owner lock) to the group of its directory, with `mode`.
/// Files of other owners are left alone: their creator shares them.
fn share_with_group(path: &FilePath, mode: u32) {
    let path = StdPath::new(OsStr::from_bytes(path.as_bytes()));
    let (Some(dir), Some(stem)) = (path.parent(), path.file_name()) else {
        return;
    };
    let Ok(dir_meta) = std::fs::metadata(dir) else {
        return;
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let uid = effective_uid();
    for entry in entries.flatten() {
        if !entry.file_name().as_bytes().starts_with(stem.as_bytes()) {
            continue;
        }
        let file = entry.path();
        let Ok(meta) = std::fs::symlink_metadata(&file) else {
            continue;
        };
        if !meta.is_file() || meta.uid() != uid {
            continue;
        }
        if meta.gid() != dir_meta.gid() {
            let _ = std::os::unix::fs::chown(&file, None, Some(dir_meta.gid()));
        }
        let _ = std::fs::set_permissions(&file, std::fs::Permissions::from_mode(mode));
    }
}

fn effective_uid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

fn effective_gid() -> u32 {
    // SAFETY: getegid has no preconditions and cannot fail.
    unsafe { libc::getegid() }
}

/// Management of a wrapper concept (listing, existence, removal) is its inner concept's: the
/// files are the same, only their group and mode differ.
macro_rules! forward_named_concept_mgmt {
    ([$($generics:tt)*] $wrapper:ty => $inner:ty) => {
        impl<$($generics)*> NamedConceptMgmt for $wrapper {
            type Configuration = <$inner as NamedConceptMgmt>::Configuration;

            fn does_exist_cfg(
                name: &FileName,
                cfg: &Self::Configuration,
            ) -> Result<bool, NamedConceptDoesExistError> {
                <$inner>::does_exist_cfg(name, cfg)
            }

            fn list_cfg(cfg: &Self::Configuration) -> Result<Vec<FileName>, NamedConceptListError> {
                <$inner>::list_cfg(cfg)
            }

            unsafe fn remove_cfg(
                name: &FileName,
                cfg: &Self::Configuration,
            ) -> Result<bool, NamedConceptRemoveError> {
                // SAFETY: the caller's guarantee, forwarded.
                unsafe { <$inner>::remove_cfg(name, cfg) }
            }

            fn remove_path_hint(value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
                <$inner>::remove_path_hint(value)
            }
        }
    };
}

// --- dynamic storage -----------------------------------------------------------------------

type FileStorage<T> = dynamic_storage::file::Storage<T>;

/// iceoryx2's file-backed dynamic storage, its file shared with the deployment group.
#[derive(Debug)]
pub struct GroupStorage<T: Debug + Send + Sync + ZeroCopySend> {
    inner: FileStorage<T>,
}

impl<T: Debug + Send + Sync + ZeroCopySend> Abandonable for GroupStorage<T> {
    unsafe fn abandon_in_place(mut this: NonNull<Self>) {
        // SAFETY: forwarded to the only field, under the caller's guarantee.
        unsafe {
            let this = this.as_mut();
            FileStorage::<T>::abandon_in_place(NonNull::from_mut(&mut this.inner));
        }
    }
}

impl<T: Debug + Send + Sync + ZeroCopySend> NamedConcept for GroupStorage<T> {
    fn name(&self) -> &FileName {
        self.inner.name()
    }
}

forward_named_concept_mgmt!([T: Debug + Send + Sync + ZeroCopySend] GroupStorage<T> => FileStorage<T>);

impl<T: Debug + Send + Sync + ZeroCopySend> DynamicStorage<T> for GroupStorage<T> {
    type Builder<'builder> = GroupStorageBuilder<'builder, T>;

    fn does_support_persistency() -> bool {
        FileStorage::<T>::does_support_persistency()
    }

    fn has_ownership(&self) -> bool {
        self.inner.has_ownership()
    }

    fn release_ownership(&self) {
        self.inner.release_ownership()
    }

    fn acquire_ownership(&self) {
        self.inner.acquire_ownership()
    }

    fn get(&self) -> &T {
        self.inner.get()
    }

    unsafe fn __internal_set_type_name_in_config(config: &mut Self::Configuration, type_name: &str) {
        // SAFETY: the caller's guarantee, forwarded.
        unsafe { FileStorage::<T>::__internal_set_type_name_in_config(config, type_name) }
    }
}

/// Builder of a [`GroupStorage`]: iceoryx2's file builder, then the file shared.
#[derive(Debug)]
pub struct GroupStorageBuilder<'builder, T: Debug + Send + Sync + ZeroCopySend> {
    inner: <FileStorage<T> as DynamicStorage<T>>::Builder<'builder>,
    name: FileName,
    config: <FileStorage<T> as NamedConceptMgmt>::Configuration,
}

impl<T: Debug + Send + Sync + ZeroCopySend> NamedConceptBuilder<GroupStorage<T>>
    for GroupStorageBuilder<'_, T>
{
    fn new(name: &FileName) -> Self {
        Self {
            inner: NamedConceptBuilder::<FileStorage<T>>::new(name),
            name: *name,
            config: Default::default(),
        }
    }

    fn config(self, config: &<GroupStorage<T> as NamedConceptMgmt>::Configuration) -> Self {
        Self {
            inner: self.inner.config(config),
            name: self.name,
            config: config.clone(),
        }
    }
}

impl<'builder, T: Debug + Send + Sync + ZeroCopySend> DynamicStorageBuilder<'builder, T, GroupStorage<T>>
    for GroupStorageBuilder<'builder, T>
{
    fn has_ownership(self, value: bool) -> Self {
        Self {
            inner: self.inner.has_ownership(value),
            ..self
        }
    }

    fn enable_global_access(self, value: bool) -> Self {
        // Global access would open the file to every user; the group is as wide as it goes.
        let _ = value;
        self
    }

    fn supplementary_size(self, value: usize) -> Self {
        Self {
            inner: self.inner.supplementary_size(value),
            ..self
        }
    }

    fn timeout(self, value: Duration) -> Self {
        Self {
            inner: self.inner.timeout(value),
            ..self
        }
    }

    fn initializer<F: FnMut(&mut MaybeUninit<T>, &mut MemoryBumpAllocator) -> bool + 'builder>(
        self,
        value: F,
    ) -> Self {
        Self {
            inner: self.inner.initializer(value),
            ..self
        }
    }

    fn create(self) -> Result<GroupStorage<T>, DynamicStorageCreateError> {
        let (name, config) = (self.name, self.config.clone());
        let inner = self.inner.create()?;
        share_with_group(&config.path_for(&name), SHARED_MODE);
        Ok(GroupStorage { inner })
    }

    fn open(self, access_mode: AccessMode) -> Result<GroupStorage<T>, DynamicStorageOpenError> {
        Ok(GroupStorage {
            inner: self.inner.open(access_mode)?,
        })
    }

    fn open_or_create(self) -> Result<GroupStorage<T>, DynamicStorageOpenOrCreateError> {
        let (name, config) = (self.name, self.config.clone());
        let inner = self.inner.open_or_create()?;
        // Shares the file only where this process created it (it owns it).
        share_with_group(&config.path_for(&name), SHARED_MODE);
        Ok(GroupStorage { inner })
    }
}

// --- static storage ------------------------------------------------------------------------

type FileStatic = static_storage::file::Storage;

/// iceoryx2's file-backed static storage (service and node configs), readable by the group.
#[derive(Debug)]
pub struct GroupStatic {
    inner: FileStatic,
}

impl Abandonable for GroupStatic {
    unsafe fn abandon_in_place(mut this: NonNull<Self>) {
        // SAFETY: forwarded to the only field, under the caller's guarantee.
        unsafe { FileStatic::abandon_in_place(NonNull::from_mut(&mut this.as_mut().inner)) }
    }
}

impl NamedConcept for GroupStatic {
    fn name(&self) -> &FileName {
        self.inner.name()
    }
}

forward_named_concept_mgmt!([] GroupStatic => FileStatic);

impl StaticStorageView for GroupStatic {
    fn len(&self) -> u64 {
        StaticStorageView::len(&self.inner)
    }

    fn is_empty(&self) -> bool {
        StaticStorageView::is_empty(&self.inner)
    }

    fn read(&self, content: &mut [u8]) -> Result<(), StaticStorageReadError> {
        StaticStorageView::read(&self.inner, content)
    }
}

impl StaticStorage for GroupStatic {
    type Builder = GroupStaticBuilder;
    type Locked = GroupStaticLocked;
    type View = <FileStatic as StaticStorage>::View;

    fn view(&self) -> &Self::View {
        self.inner.view()
    }

    fn release_ownership(&self) {
        self.inner.release_ownership()
    }

    fn acquire_ownership(&self) {
        self.inner.acquire_ownership()
    }
}

/// A [`GroupStatic`] being written; unlocking it shares the file with the group.
#[derive(Debug)]
pub struct GroupStaticLocked {
    inner: <FileStatic as StaticStorage>::Locked,
    path: FilePath,
}

impl Abandonable for GroupStaticLocked {
    unsafe fn abandon_in_place(mut this: NonNull<Self>) {
        // SAFETY: forwarded to the field that owns resources, under the caller's guarantee.
        unsafe {
            <FileStatic as StaticStorage>::Locked::abandon_in_place(NonNull::from_mut(
                &mut this.as_mut().inner,
            ))
        }
    }
}

impl NamedConcept for GroupStaticLocked {
    fn name(&self) -> &FileName {
        self.inner.name()
    }
}

impl StaticStorageLocked<GroupStatic> for GroupStaticLocked {
    fn unlock(self, contents: &[u8]) -> Result<GroupStatic, StaticStorageUnlockError> {
        let path = self.path;
        let inner = self.inner.unlock(contents)?;
        share_with_group(&path, STATIC_MODE);
        Ok(GroupStatic { inner })
    }
}

/// Builder of a [`GroupStatic`].
#[derive(Debug)]
pub struct GroupStaticBuilder {
    inner: <FileStatic as StaticStorage>::Builder,
    name: FileName,
    config: <FileStatic as NamedConceptMgmt>::Configuration,
}

impl NamedConceptBuilder<GroupStatic> for GroupStaticBuilder {
    fn new(name: &FileName) -> Self {
        Self {
            inner: NamedConceptBuilder::<FileStatic>::new(name),
            name: *name,
            config: Default::default(),
        }
    }

    fn config(self, config: &<GroupStatic as NamedConceptMgmt>::Configuration) -> Self {
        Self {
            inner: self.inner.config(config),
            name: self.name,
            config: config.clone(),
        }
    }
}

impl StaticStorageBuilder<GroupStatic> for GroupStaticBuilder {
    fn has_ownership(self, value: bool) -> Self {
        Self {
            inner: self.inner.has_ownership(value),
            ..self
        }
    }

    fn create_locked(self) -> Result<GroupStaticLocked, StaticStorageCreateError> {
        let path = self.config.path_for(&self.name);
        Ok(GroupStaticLocked {
            inner: self.inner.create_locked()?,
            path,
        })
    }

    fn open(self, timeout: Duration) -> Result<GroupStatic, StaticStorageOpenError> {
        Ok(GroupStatic {
            inner: self.inner.open(timeout)?,
        })
    }
}

// --- monitoring ----------------------------------------------------------------------------

type FileMonitoring = monitoring::file_lock::FileLockMonitoring;

/// iceoryx2's file-lock node monitoring, its guard files readable by the group (so members
/// can tell a dead node from a live one).
#[derive(Debug)]
pub struct GroupMonitoring;

forward_named_concept_mgmt!([] GroupMonitoring => FileMonitoring);

impl Monitoring for GroupMonitoring {
    type Token = <FileMonitoring as Monitoring>::Token;
    type Monitor = <FileMonitoring as Monitoring>::Monitor;
    type Cleaner = <FileMonitoring as Monitoring>::Cleaner;
    type Builder = GroupMonitoringBuilder;
}

/// Builder of [`GroupMonitoring`]'s token, monitor and cleaner.
#[derive(Debug)]
pub struct GroupMonitoringBuilder {
    inner: <FileMonitoring as Monitoring>::Builder,
    name: FileName,
    config: <FileMonitoring as NamedConceptMgmt>::Configuration,
}

impl NamedConceptBuilder<GroupMonitoring> for GroupMonitoringBuilder {
    fn new(name: &FileName) -> Self {
        Self {
            inner: NamedConceptBuilder::<FileMonitoring>::new(name),
            name: *name,
            config: Default::default(),
        }
    }

    fn config(self, config: &<GroupMonitoring as NamedConceptMgmt>::Configuration) -> Self {
        Self {
            inner: self.inner.config(config),
            name: self.name,
            config: config.clone(),
        }
    }
}

impl MonitoringBuilder<GroupMonitoring> for GroupMonitoringBuilder {
    fn token(self) -> Result<<GroupMonitoring as Monitoring>::Token, MonitoringCreateTokenError> {
        let path = self.config.path_for(&self.name);
        let token = self.inner.token()?;
        share_with_group(&path, SHARED_MODE);
        Ok(token)
    }

    fn monitor(self) -> Result<<GroupMonitoring as Monitoring>::Monitor, MonitoringCreateMonitorError> {
        self.inner.monitor()
    }

    fn cleaner(self) -> Result<<GroupMonitoring as Monitoring>::Cleaner, MonitoringCreateCleanerError> {
        self.inner.cleaner()
    }
}

// --- the service type ----------------------------------------------------------------------

/// The iceoryx2 service type of the group access model (see the module docs). Every peer of a
/// dgvd configured with `access.directory` uses it, with [`iceoryx2_config`] for that
/// directory.
#[derive(Debug, Clone)]
pub struct GroupService {}

impl iceoryx2::service::Service for GroupService {
    type StaticStorage = GroupStatic;
    type ConfigSerializer = iceoryx2_cal::serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = GroupStorage<T>;
    type Bag = iceoryx2_cal::bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = GroupStorage<T>;
    type ServiceNameHasher = iceoryx2_cal::hash::recommended::Recommended;
    type SharedMemory = Memory<PoolAllocator, GroupStorage<AllocatorDetails<PoolAllocator>>>;
    type ResizableSharedMemory =
        iceoryx2_cal::resizable_shared_memory::dynamic::DynamicMemory<PoolAllocator, Self::SharedMemory>;
    type Connection = Connection<GroupStorage<SharedManagementData>>;
    type Event = GenericUnixDatagramSocketTrigger<
        RelocatableCountingBitSet,
        GroupStorage<EventTriggerState<RelocatableCountingBitSet, ()>>,
    >;
    type Monitoring = GroupMonitoring;
    type Reactor = iceoryx2_cal::reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        iceoryx2_cal::arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> = GroupStorage<KeyType>;
    type BlackboardPayload = Memory<BumpAllocator, GroupStorage<AllocatorDetails<BumpAllocator>>>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<GroupService> for GroupService {}

// --- the deployment directory --------------------------------------------------------------

/// Why a deployment directory cannot be used.
#[derive(Debug)]
pub enum DirectoryError {
    /// The path is not absolute.
    NotAbsolute(PathBuf),
    /// It does not exist or cannot be read.
    Missing(PathBuf, std::io::Error),
    /// It is not a directory.
    NotADirectory(PathBuf),
    /// Users outside its group have access (mode shown in octal).
    OpenToOthers(PathBuf, u32),
    /// Its group has no read, write and search access (mode shown in octal).
    ClosedToGroup(PathBuf, u32),
    /// The calling process is neither its owner nor in its group, nor root.
    NotAMember(PathBuf, u32),
    /// A subdirectory could not be created or given the directory's group.
    Subdirectory(PathBuf, std::io::Error),
}

impl fmt::Display for DirectoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotAbsolute(p) => {
                write!(f, "access.directory `{}` must be an absolute path", p.display())
            }
            Self::Missing(p, e) => write!(
                f,
                "access.directory `{}` cannot be used: {e} (create it with the group of the \
                 clients, mode 2770, for example by the unit's RuntimeDirectory=)",
                p.display()
            ),
            Self::NotADirectory(p) => {
                write!(f, "access.directory `{}` is not a directory", p.display())
            }
            Self::OpenToOthers(p, mode) => write!(
                f,
                "access.directory `{}` has mode {mode:04o}: users outside its group must have no \
                 access (allowed: others' bits 0, for example 2770)",
                p.display()
            ),
            Self::ClosedToGroup(p, mode) => write!(
                f,
                "access.directory `{}` has mode {mode:04o}: its group needs read, write and \
                 search access (allowed: group bits 7, for example 2770)",
                p.display()
            ),
            Self::NotAMember(p, gid) => write!(
                f,
                "access.directory `{}` belongs to group {gid}, and this process is neither its \
                 owner nor in that group",
                p.display()
            ),
            Self::Subdirectory(p, e) => {
                write!(f, "cannot prepare `{}` for the group: {e}", p.display())
            }
        }
    }
}

impl std::error::Error for DirectoryError {}

fn in_group(gid: u32) -> bool {
    if effective_gid() == gid {
        return true;
    }
    // SAFETY: with a zero-length buffer getgroups only returns the count.
    let count = unsafe { libc::getgroups(0, core::ptr::null_mut()) };
    if count <= 0 {
        return false;
    }
    let mut groups = vec![0 as libc::gid_t; count as usize];
    // SAFETY: the buffer holds `count` entries.
    let count = unsafe { libc::getgroups(count, groups.as_mut_ptr()) };
    count > 0 && groups[..count as usize].contains(&gid)
}

/// Checks a deployment directory and prepares it for iceoryx2: it must be absolute, a
/// directory, without access for users outside its group, with full access for its group, and
/// the caller must be its owner, a member of its group or root. Creates `services/` and
/// `nodes/` in it (mode 0770 and the directory's group; setgid where the directory is, so the
/// node directories iceoryx2 makes in `nodes/` take that group too) where they are missing.
pub fn prepare_directory(dir: &StdPath) -> Result<(), DirectoryError> {
    if !dir.is_absolute() {
        return Err(DirectoryError::NotAbsolute(dir.to_owned()));
    }
    let meta = std::fs::metadata(dir).map_err(|e| DirectoryError::Missing(dir.to_owned(), e))?;
    if !meta.is_dir() {
        return Err(DirectoryError::NotADirectory(dir.to_owned()));
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o007 != 0 {
        return Err(DirectoryError::OpenToOthers(dir.to_owned(), mode));
    }
    if mode & 0o070 != 0o070 {
        return Err(DirectoryError::ClosedToGroup(dir.to_owned(), mode));
    }
    let uid = effective_uid();
    if uid != 0 && uid != meta.uid() && !in_group(meta.gid()) {
        return Err(DirectoryError::NotAMember(dir.to_owned(), meta.gid()));
    }
    let config = iceoryx2::config::Config::default();
    for sub in [
        config.global.service.directory.as_bytes(),
        config.global.node.directory.as_bytes(),
    ] {
        let path = dir.join(OsStr::from_bytes(sub));
        if path.is_dir() {
            continue;
        }
        let fail = |e| DirectoryError::Subdirectory(path.clone(), e);
        match std::fs::create_dir(&path) {
            Ok(()) => {}
            // Another peer created it at the same moment.
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(fail(e)),
        }
        let created = std::fs::metadata(&path).map_err(fail)?;
        if created.gid() != meta.gid() {
            std::os::unix::fs::chown(&path, None, Some(meta.gid())).map_err(fail)?;
        }
        // In a setgid directory the kernel gives the new one the setgid bit; systemd's
        // RestrictSUIDSGID= refuses a chmod that names it, so only widen what the umask took.
        let mode = created.mode() & 0o7777;
        let wanted = SUBDIRECTORY_MODE | (mode & 0o2000);
        if mode != wanted {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(wanted)).map_err(fail)?;
        }
    }
    Ok(())
}

/// The iceoryx2 config of a [`GroupService`] peer: iceoryx2's defaults with every file under
/// `dir`.
pub fn iceoryx2_config(dir: &StdPath) -> Result<iceoryx2::config::Config, DirectoryError> {
    let mut bytes = dir.as_os_str().as_bytes().to_vec();
    if !bytes.ends_with(b"/") {
        bytes.push(b'/');
    }
    let path = Path::new(&bytes).map_err(|_| {
        DirectoryError::Missing(
            dir.to_owned(),
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a valid iceoryx2 path"),
        )
    })?;
    let mut config = iceoryx2::config::Config::default();
    config.global.set_root_path(&path);
    Ok(config)
}

// --- choosing the service type -------------------------------------------------------------

/// Who may exchange messages with a dgvd, as its config says (`access.directory`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Access {
    /// iceoryx2's own service type and places (`/dev/shm`, `/tmp/iceoryx2`): only processes of
    /// dgvd's user (and root) can open its files. What the Python clients speak.
    #[default]
    Owner,
    /// [`GroupService`] under this deployment directory: the members of its group.
    Group(PathBuf),
}

/// Work to run on the service type an [`Access`] selects (a generic function, which a closure
/// cannot be).
pub trait WithService {
    /// What the work returns.
    type Output;
    /// Runs the work with service type `S` and the iceoryx2 config its peers must share.
    fn run<S: iceoryx2::service::Service>(self, iceoryx2_config: &iceoryx2::config::Config) -> Self::Output;
}

impl Access {
    /// `Group(dir)` where `dir` is given, else `Owner`.
    pub fn from_directory(dir: Option<&StdPath>) -> Self {
        dir.map_or(Self::Owner, |d| Self::Group(d.to_owned()))
    }

    /// Runs `work` on the service type this access selects; for `Group`, after
    /// [`prepare_directory`].
    pub fn with_service<W: WithService>(&self, work: W) -> Result<W::Output, DirectoryError> {
        match self {
            Self::Owner => {
                Ok(work.run::<iceoryx2::prelude::ipc::Service>(iceoryx2::config::Config::global_config()))
            }
            Self::Group(dir) => {
                prepare_directory(dir)?;
                Ok(work.run::<GroupService>(&iceoryx2_config(dir)?))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str, mode: u32) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dgv-access-unit-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(mode)).unwrap();
        dir
    }

    #[test]
    fn a_deployment_directory_open_to_others_or_closed_to_its_group_is_refused_naming_the_key() {
        for (mode, expected) in [
            (0o2775, "others' bits 0"),
            (0o2750, "group bits 7"),
            (0o777, "others' bits 0"),
        ] {
            let dir = scratch(&format!("{mode:o}"), mode);
            let err = prepare_directory(&dir).unwrap_err().to_string();
            assert!(
                err.contains("access.directory") && err.contains(expected),
                "{mode:o}: {err}"
            );
            std::fs::remove_dir_all(&dir).unwrap();
        }
        let err = prepare_directory(StdPath::new("run/dgv"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("absolute"), "{err}");
        let err = prepare_directory(StdPath::new("/nonexistent/dgv"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("2770"), "{err}");
    }

    #[test]
    fn preparing_a_directory_makes_services_and_nodes_for_its_group() {
        let dir = scratch("prepare", 0o2770);
        prepare_directory(&dir).unwrap();
        for sub in ["services", "nodes"] {
            let meta = std::fs::metadata(dir.join(sub)).unwrap();
            assert_eq!(meta.mode() & 0o770, 0o770, "{sub}");
            assert_eq!(meta.mode() & 0o007, 0, "{sub}");
            assert_eq!(meta.gid(), std::fs::metadata(&dir).unwrap().gid(), "{sub}");
        }
        // Idempotent: a second peer finds them.
        prepare_directory(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn every_file_a_group_service_creates_is_in_the_directory_and_shared_with_its_group() {
        use iceoryx2::prelude::*;
        let dir = scratch("files", 0o2770);
        prepare_directory(&dir).unwrap();
        let config = iceoryx2_config(&dir).unwrap();
        let node = NodeBuilder::new()
            .config(&config)
            .create::<GroupService>()
            .unwrap();
        let service = node
            .service_builder(&"dgv-access-unit/topic".try_into().unwrap())
            .publish_subscribe::<u64>()
            .open_or_create()
            .unwrap();
        let publisher = service.publisher_builder().create().unwrap();
        let subscriber = service.subscriber_builder().create().unwrap();
        publisher.send_copy(42).unwrap();
        assert_eq!(*subscriber.receive().unwrap().unwrap().payload(), 42);
        let mut files = Vec::new();
        let mut stack = vec![dir.clone()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let meta = e.metadata().unwrap();
                if meta.is_dir() {
                    stack.push(e.path());
                } else {
                    files.push((e.path(), meta.mode() & 0o777));
                }
            }
        }
        assert!(files.len() >= 8, "{files:?}");
        for (path, mode) in &files {
            assert_eq!(mode & 0o007, 0, "{} {mode:o}", path.display());
            assert_eq!(mode & 0o040, 0o040, "{} {mode:o}", path.display());
            assert_eq!(
                mode & 0o600,
                (mode & 0o060) << 3,
                "{} {mode:o}: the group may do what the owner may",
                path.display()
            );
        }
        drop((publisher, subscriber, service, node));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
