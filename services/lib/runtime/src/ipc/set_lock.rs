//! One set per prefix: the launcher holds an exclusive `flock(2)` on the
//! prefix's lock file for as long as its set runs, so a second set (or a
//! publishing tool) on the same prefix is refused, naming the holder's
//! PID, instead of joining the running set and commanding its rotors. The
//! kernel releases the lock when its holder dies, however it dies.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

use rustix::fs::{FlockOperation, flock};

/// Why a prefix's lock was not taken.
#[derive(Debug, thiserror::Error)]
pub enum SetLockError {
    /// Another live process holds it.
    #[error(
        "prefix `{prefix}` is held by a running set (launcher PID {pid}): choose another \
         --prefix, or stop that set first"
    )]
    Held {
        /// The prefix.
        prefix: String,
        /// The holder's PID, as it wrote it (0 if unreadable).
        pid: u32,
    },
    /// The lock file could not be made or locked.
    #[error("the lock file {path}: {source}")]
    Io {
        /// The lock file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
}

/// The held lock of one prefix; released (and its file removed) on drop.
#[derive(Debug)]
pub struct SetLock {
    file: File,
    path: PathBuf,
}

impl SetLock {
    /// The lock file of `prefix` in `dir` (hidden: not one of the
    /// prefix's iceoryx2 files).
    pub fn path(dir: &Path, prefix: &str) -> PathBuf {
        dir.join(format!(".rollo-set-{}.lock", super::sanitize(prefix)))
    }

    /// Takes the lock of `prefix` in `dir` (owner-only), writing this
    /// process's PID in it, or says who holds it.
    pub fn acquire(dir: &Path, prefix: &str) -> Result<Self, SetLockError> {
        let path = Self::path(dir, prefix);
        let io = |source| SetLockError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .mode(0o600)
                .open(&path)
                .map_err(io)?;
            match flock(&file, FlockOperation::NonBlockingLockExclusive) {
                Ok(()) => {}
                Err(rustix::io::Errno::WOULDBLOCK) => {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    return Err(SetLockError::Held {
                        prefix: prefix.to_string(),
                        pid: text.trim().parse().unwrap_or(0),
                    });
                }
                Err(e) => return Err(io(e.into())),
            }
            // A holder that released it may have removed the file we
            // opened: the lock counts only on the file still at the path.
            let same = std::fs::metadata(&path)
                .is_ok_and(|m| file.metadata().is_ok_and(|f| f.ino() == m.ino()));
            if !same {
                continue;
            }
            file.set_len(0).map_err(io)?;
            file.rewind().map_err(io)?;
            writeln!(file, "{}", std::process::id()).map_err(io)?;
            return Ok(Self { file, path });
        }
    }
}

impl SetLock {
    /// The PID of the process holding `prefix`'s lock in `dir`, if a live
    /// one does. Read from the kernel's table of locks (`/proc/locks`), so
    /// that looking never takes the lock, not even for an instant in which
    /// a launcher starting would find it held.
    pub fn holder(dir: &Path, prefix: &str) -> Option<u32> {
        let meta = std::fs::metadata(Self::path(dir, prefix)).ok()?;
        let (dev, ino) = (meta.dev(), meta.ino());
        let (major, minor) = (libc::major(dev), libc::minor(dev));
        let want = format!("{major:02x}:{minor:02x}:{ino}");
        let locks = std::fs::read_to_string("/proc/locks").ok()?;
        locks.lines().find_map(|l| {
            // `1: FLOCK  ADVISORY  WRITE 1234 08:01:5678 0 EOF`
            let f: Vec<&str> = l.split_whitespace().collect();
            (f.get(1) == Some(&"FLOCK") && f.get(5) == Some(&want.as_str()))
                .then(|| f.get(4)?.parse().ok())
                .flatten()
        })
    }
}

impl Drop for SetLock {
    fn drop(&mut self) {
        // Removed while still held, so nobody takes a lock on a file
        // about to go; then the descriptor's close releases it.
        let _ = std::fs::remove_file(&self.path);
        let _ = flock(&self.file, FlockOperation::Unlock);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_holder_is_read_without_taking_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(SetLock::holder(dir.path(), "h"), None, "no file");
        let held = SetLock::acquire(dir.path(), "h").unwrap();
        assert_eq!(SetLock::holder(dir.path(), "h"), Some(std::process::id()));
        drop(held);
        assert_eq!(SetLock::holder(dir.path(), "h"), None, "released");
        // A file left by a dead holder is no holder.
        std::fs::write(SetLock::path(dir.path(), "h"), "1\n").unwrap();
        assert_eq!(SetLock::holder(dir.path(), "h"), None);
    }

    #[test]
    fn a_second_set_on_a_held_prefix_is_refused_with_the_holders_pid() {
        let dir = tempfile::tempdir().unwrap();
        let first = SetLock::acquire(dir.path(), "clash").unwrap();
        let mode = std::fs::metadata(SetLock::path(dir.path(), "clash"))
            .unwrap()
            .mode();
        assert_eq!(mode & 0o077, 0, "owner-only: {mode:o}");
        // Another open file description conflicts, even in this process.
        match SetLock::acquire(dir.path(), "clash") {
            Err(SetLockError::Held { prefix, pid }) => {
                assert_eq!(prefix, "clash");
                assert_eq!(pid, std::process::id());
            }
            other => panic!("{other:?}"),
        }
        // Another prefix is free.
        let other = SetLock::acquire(dir.path(), "other").unwrap();
        drop(other);
        drop(first);
        assert!(!SetLock::path(dir.path(), "clash").exists());
        let again = SetLock::acquire(dir.path(), "clash").unwrap();
        drop(again);
    }
}
