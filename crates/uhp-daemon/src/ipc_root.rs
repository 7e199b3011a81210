//! Where the daemon's iceoryx2 files live, and who may open them.
//!
//! iceoryx2 keeps its service and node files under a root directory (by
//! default the world-writable `/tmp/iceoryx2`) and its shared memory in
//! `/dev/shm`, named `<prefix><hash of the service name><suffix>`. In that
//! shared root any local user can create the daemon's service first (the
//! daemon then cannot start, and a subscriber reads the other process's
//! numbers) or pre-create the shared-memory names it will need.
//!
//! A private root ([`Iceoryx2Root::Private`], `outputs.iceoryx2_root`) is a
//! directory that only the daemon's user can write (checked at start), and
//! each start draws a fresh random prefix, so nobody can guess the names in
//! `/dev/shm` in advance. The daemon writes the iceoryx2 configuration that
//! subscribers need (root and prefix) to `<root>/iceoryx2.toml` (mode 0640:
//! the daemon's group may read it).

use crate::publish::PublishError;
use iceoryx2::config::Config;
use std::io::Read;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The file in a private root that tells subscribers how to open it.
pub const CONFIG_FILE: &str = "iceoryx2.toml";

/// Where iceoryx2's files live.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Iceoryx2Root {
    /// iceoryx2's default (`/tmp/iceoryx2`, prefix `iox2_`), shared by every
    /// user of the machine: for development and tests.
    Shared,
    /// A directory owned by the daemon's user, not writable by others.
    Private(PathBuf),
}

impl Iceoryx2Root {
    /// From `outputs.iceoryx2_root` (absent: shared).
    pub fn from_setting(setting: Option<&Path>) -> Iceoryx2Root {
        match setting {
            Some(p) => Iceoryx2Root::Private(p.to_path_buf()),
            None => Iceoryx2Root::Shared,
        }
    }
}

fn error(root: &Path, what: &'static str, detail: String) -> PublishError {
    PublishError {
        service: format!("(root {})", root.display()),
        what,
        detail,
    }
}

/// The iceoryx2 configuration text of a root and prefix (also the content
/// of `<root>/iceoryx2.toml`).
fn config_text(root: &Path, prefix: &str) -> String {
    let mut root = root.display().to_string();
    if !root.ends_with('/') {
        root.push('/');
    }
    format!("# Written by uhp-daemon at start: open its services with this iceoryx2 configuration.\n[global]\nroot-path = \"{root}\"\nprefix = \"{prefix}\"\n")
}

fn parse(root: &Path, text: &str) -> Result<Config, PublishError> {
    toml::from_str(text).map_err(|e| error(root, "bad iceoryx2 configuration", e.to_string()))
}

/// A fresh prefix: `uhp_` and 16 random hex digits.
fn random_prefix(root: &Path) -> Result<String, PublishError> {
    let mut bytes = [0u8; 8];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(|e| error(root, "cannot read /dev/urandom", e.to_string()))?;
    Ok(format!("uhp_{:016x}_", u64::from_ne_bytes(bytes)))
}

/// Create the private root if needed (mode 0750) and check that only this
/// process's user can write it.
fn check_private_dir(root: &Path) -> Result<(), PublishError> {
    create_private_dir(root)?;
    check_existing_dir(root)
}

/// Create the private root (mode 0750) unless it exists; true if created.
fn create_private_dir(root: &Path) -> Result<bool, PublishError> {
    if !root.is_absolute() {
        return Err(error(root, "not an absolute path", String::new()));
    }
    match std::fs::create_dir(root) {
        Ok(()) => std::fs::set_permissions(root, std::fs::Permissions::from_mode(0o750))
            .map(|()| true)
            .map_err(|e| {
                let _ = std::fs::remove_dir(root);
                error(root, "cannot set the mode", e.to_string())
            }),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(error(root, "cannot create the directory", e.to_string())),
    }
}

/// What [`publisher_config`] checks of a private root, leaving nothing
/// behind (`check-config`): an existing directory gets the same checks; a
/// missing one is created as `run` would, checked and removed again.
pub fn check_root(root: &Iceoryx2Root) -> Result<(), PublishError> {
    let Iceoryx2Root::Private(root) = root else {
        return Ok(());
    };
    let created = create_private_dir(root)?;
    let checked = check_existing_dir(root);
    if created {
        let _ = std::fs::remove_dir(root);
    }
    checked
}

/// An existing private root: a directory (not a symlink) of this process's
/// user, not writable by group or others, in which it may create files.
fn check_existing_dir(root: &Path) -> Result<(), PublishError> {
    let md = std::fs::symlink_metadata(root)
        .map_err(|e| error(root, "cannot read the directory", e.to_string()))?;
    // SAFETY: geteuid has no preconditions.
    let euid = unsafe { libc::geteuid() };
    if !md.file_type().is_dir() {
        return Err(error(
            root,
            "is not a directory",
            "(a symlink is refused)".into(),
        ));
    }
    if md.uid() != euid {
        return Err(error(
            root,
            "is owned by another user",
            format!("owner uid {}, this process runs as uid {euid}", md.uid()),
        ));
    }
    if md.mode() & 0o022 != 0 {
        return Err(error(
            root,
            "is writable by group or others",
            format!("mode {:o}: make it 0750 or stricter", md.mode() & 0o7777),
        ));
    }
    may_create_in(root).map_err(|e| error(root, "cannot create files in it", e.to_string()))
}

/// Whether this process may create files in `dir` (access(2): write and
/// search permission, a read-only file system included).
fn may_create_in(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
        .map_err(|_| std::io::Error::other("a NUL byte in the path"))?;
    // SAFETY: a valid NUL-terminated path.
    if unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The configuration a publisher (the daemon) uses: for a private root,
/// the checked directory, after removing what dead processes of the
/// previous start left, with a fresh prefix written to `<root>/iceoryx2.toml`.
pub fn publisher_config(root: &Iceoryx2Root) -> Result<PublisherConfig, PublishError> {
    let root = match root {
        Iceoryx2Root::Shared => {
            return Ok(PublisherConfig {
                config: Config::global_config().clone(),
                _segment: None,
                _lock: None,
            })
        }
        Iceoryx2Root::Private(p) => p,
    };
    check_private_dir(root)?;
    let lock = lock_root(root)?;
    let file = root.join(CONFIG_FILE);
    if let Ok(old) = std::fs::read_to_string(&file) {
        if let Ok(old) = parse(root, &old) {
            // The previous start's prefix (its daemon is gone: this one holds
            // the lock): what its dead processes left, then its management
            // segment (left by a SIGKILL; claimed first, so the cleanup's
            // own node does not create it world-writable).
            let segment = ManagementSegment::claim(&old);
            crate::publish::cleanup_dead_nodes(&old);
            drop(segment);
        }
    }
    let text = config_text(root, &random_prefix(root)?);
    let config = parse(root, &text)?;
    let segment = ManagementSegment::create(&config)
        .map_err(|e| error(root, "cannot create the management segment", e.to_string()))?;
    let tmp = root.join(format!("{CONFIG_FILE}.tmp"));
    let _ = std::fs::remove_file(&tmp);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o640)
        .open(&tmp)
        .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()))
        .and_then(|()| std::fs::rename(&tmp, &file))
        .map_err(|e| error(root, "cannot write iceoryx2.toml", e.to_string()))?;
    Ok(PublisherConfig {
        config,
        _segment: Some(segment),
        _lock: lock,
    })
}

/// A publisher's configuration and its hold on a private root.
pub struct PublisherConfig {
    pub config: Config,
    /// This start's management segment (None in the shared root), removed
    /// when the daemon stops.
    _segment: Option<ManagementSegment>,
    /// The locked `<root>/daemon.lock` (None in the shared root): one
    /// daemon per private root, so a second one cannot replace the prefix
    /// the first one's subscribers read.
    _lock: Option<std::fs::File>,
}

/// iceoryx2's global management segment of a prefix: one shared-memory
/// object (`/dev/shm/<prefix><sha1 of its type>_node.<version>.global_mgmt`,
/// 16 bytes: a version word and a node counter) that every process opens to
/// number its nodes. iceoryx2 0.10 creates it world-writable (0666) and
/// never removes it, so with a fresh prefix per start one would be left per
/// start. The daemon creates it itself, mode 0600 (like every other object
/// of its private root), before its first node, and removes it when it
/// stops; iceoryx2 then only opens it.
pub struct ManagementSegment {
    name: std::ffi::CString,
}

/// The iceoryx2 version in the segment's name and its first word.
const ICEORYX2_VERSION: (u16, u16, u16) = (0, 10, 0);

impl ManagementSegment {
    /// The object's name (with its leading `/`) under `config`'s prefix.
    pub fn name(config: &Config) -> String {
        use iceoryx2_cal::hash::Hash;
        let type_hash = iceoryx2_cal::hash::sha1::Sha1::new(
            b"iceoryx2::node::global_management_segment::State",
        )
        .value();
        let (major, minor, patch) = ICEORYX2_VERSION;
        format!(
            "/{}{}_node.{major}_{minor}_{patch}{}",
            config.global.prefix,
            String::from(&type_hash),
            config.global.node.global_mgmt_suffix
        )
    }

    /// Create it (exclusively: a fresh prefix's object that exists already
    /// was made by someone else), mode 0600, initialised as iceoryx2 would.
    fn create(config: &Config) -> std::io::Result<ManagementSegment> {
        let name = std::ffi::CString::new(Self::name(config)).map_err(std::io::Error::other)?;
        // SAFETY: a valid NUL-terminated name; the fd is closed below.
        let fd = unsafe {
            libc::shm_open(
                name.as_ptr(),
                libc::O_RDWR | libc::O_CREAT | libc::O_EXCL | libc::O_CLOEXEC,
                0o600,
            )
        };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: shm_open returned a new descriptor this function owns.
        let file = unsafe { <std::fs::File as std::os::fd::FromRawFd>::from_raw_fd(fd) };
        let segment = ManagementSegment { name };
        // iceoryx2's layout: #[repr(C)] { version: AtomicU64, State { node_counter: AtomicU32 } }.
        let (major, minor, patch) = ICEORYX2_VERSION;
        let version = ((major as u64) << 32) | ((minor as u64) << 16) | patch as u64;
        let mut bytes = [0u8; 16];
        bytes[..8].copy_from_slice(&version.to_ne_bytes());
        std::io::Write::write_all(&mut &file, &bytes)?;
        // The mode whatever the umask.
        file.set_permissions(std::fs::Permissions::from_mode(0o600))?;
        Ok(segment)
    }

    /// The object of an old prefix, to remove: created if missing (so that
    /// nobody else creates it while the old prefix is cleaned up).
    fn claim(config: &Config) -> ManagementSegment {
        Self::create(config).unwrap_or_else(|_| ManagementSegment {
            name: std::ffi::CString::new(Self::name(config)).unwrap_or_default(),
        })
    }
}

impl Drop for ManagementSegment {
    fn drop(&mut self) {
        // SAFETY: a valid NUL-terminated name.
        unsafe { libc::shm_unlink(self.name.as_ptr()) };
    }
}

/// Take `<root>/daemon.lock` (flock, released when the process ends, even
/// by SIGKILL) and write this pid into it; refuse if a live process holds it.
fn lock_root(root: &Path) -> Result<Option<std::fs::File>, PublishError> {
    use std::io::{Seek, Write};
    use std::os::fd::AsRawFd;
    let path = root.join("daemon.lock");
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o640)
        .open(&path)
        .map_err(|e| error(root, "cannot open daemon.lock", e.to_string()))?;
    // SAFETY: flock on a file descriptor this function owns.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let mut holder = String::new();
        let _ = f.read_to_string(&mut holder);
        let who = holder
            .trim()
            .parse::<i32>()
            .map(describe_process)
            .unwrap_or_else(|_| "another process".into());
        return Err(error(
            root,
            "refusing to publish: another daemon publishes in this iceoryx2 root",
            format!("held by {who}"),
        ));
    }
    let pid = std::process::id();
    f.set_len(0)
        .and_then(|()| f.rewind())
        .and_then(|()| writeln!(f, "{pid}"))
        .map_err(|e| error(root, "cannot write daemon.lock", e.to_string()))?;
    Ok(Some(f))
}

/// The configuration a subscriber uses: for a private root, the one the
/// running daemon wrote to `<root>/iceoryx2.toml`.
pub fn subscriber_config(root: &Iceoryx2Root) -> Result<Config, PublishError> {
    let root = match root {
        Iceoryx2Root::Shared => return Ok(Config::global_config().clone()),
        Iceoryx2Root::Private(p) => p,
    };
    let file = root.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&file).map_err(|e| {
        error(
            root,
            "no daemon configuration to read",
            format!(
                "{}: {e} (is the daemon running, and may this user read its root?)",
                file.display()
            ),
        )
    })?;
    let config = parse(root, &text)?;
    // A stopped daemon removed its management segment: opening a node now
    // would make iceoryx2 create it again, world-writable, and leave it.
    let segment = ManagementSegment::name(&config);
    if !Path::new("/dev/shm").join(&segment[1..]).exists() {
        return Err(error(
            root,
            "no daemon runs in this root",
            format!(
                "the prefix of {} is gone (the daemon stopped)",
                file.display()
            ),
        ));
    }
    Ok(config)
}

/// Who a process is, for a log line: `pid 1234 (python3, user mallory)`.
pub fn describe_process(pid: i32) -> String {
    let comm = std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "?".into());
    let uid = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Uid:"))
                .and_then(|l| l.split_whitespace().next())
                .and_then(|u| u.parse::<u32>().ok())
        });
    match uid {
        Some(uid) => format!("pid {pid} ({comm}, user {})", user_name(uid)),
        None => format!("pid {pid} ({comm})"),
    }
}

fn user_name(uid: u32) -> String {
    std::fs::read_to_string("/etc/passwd")
        .ok()
        .and_then(|p| {
            p.lines().find_map(|l| {
                let mut f = l.split(':');
                let name = f.next()?;
                (f.nth(1)?.parse::<u32>().ok()? == uid).then(|| name.to_string())
            })
        })
        .unwrap_or_else(|| format!("uid {uid}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_written_configuration_parses_to_its_root_and_prefix() {
        let c = parse(
            Path::new("/x"),
            &config_text(Path::new("/run/u/iceoryx2"), "uhp_0123456789abcdef_"),
        )
        .unwrap();
        assert_eq!(c.global.root_path().to_string(), "/run/u/iceoryx2/");
        assert_eq!(c.global.prefix.to_string(), "uhp_0123456789abcdef_");
    }

    #[test]
    fn prefixes_differ_between_starts() {
        let p = Path::new("/x");
        assert_ne!(random_prefix(p).unwrap(), random_prefix(p).unwrap());
    }

    #[test]
    fn a_world_writable_root_is_refused() {
        let d = std::env::temp_dir().join(format!("uhp-root-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir(&d).unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check_private_dir(&d).unwrap_err();
        assert_eq!(
            (e.what, e.detail.as_str()),
            (
                "is writable by group or others",
                "mode 777: make it 0750 or stricter"
            ),
            "{e}"
        );
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o750)).unwrap();
        check_private_dir(&d).unwrap();
        let e = check_private_dir(Path::new("relative/root")).unwrap_err();
        assert_eq!(e.what, "not an absolute path", "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_management_segment_is_the_one_iceoryx2_opens_and_is_0600() {
        // A fresh prefix: the daemon's object, then a node as iceoryx2 makes
        // it. Same name and layout: iceoryx2 opens it (its node counter goes
        // to 1) and creates no other one; after a change of iceoryx2 this
        // test says so.
        let d = std::env::temp_dir().join(format!("uhp-segment-test-{}", std::process::id()));
        let prefix = random_prefix(&d).unwrap();
        let config = parse(&d, &config_text(&d, &prefix)).unwrap();
        let name = ManagementSegment::name(&config);
        let path = Path::new("/dev/shm").join(&name[1..]);
        let segment = ManagementSegment::create(&config).unwrap();
        assert_eq!(
            std::fs::metadata(&path).unwrap().mode() & 0o7777,
            0o600,
            "{}",
            path.display()
        );
        assert!(ManagementSegment::create(&config).is_err(), "created twice");
        crate::publish::cleanup_dead_nodes(&config);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(u32::from_ne_bytes(bytes[8..12].try_into().unwrap()), 1);
        let mgmt: Vec<_> = std::fs::read_dir("/dev/shm")
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&prefix))
            .collect();
        assert_eq!(mgmt, vec![name[1..].to_string()]);
        drop(segment);
        assert!(!path.exists(), "not removed: {}", path.display());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_process_is_described_by_command_and_user() {
        let me = describe_process(std::process::id() as i32);
        assert!(
            me.starts_with(&format!("pid {} (", std::process::id())),
            "{me}"
        );
        assert!(me.contains("user "), "{me}");
    }
}
