//! Atomic file output: every file ndfi writes (images, POV-Ray scenes, MMPLD
//! files, imposters, effective-BRDF tables) goes to a temporary sibling,
//! is synced, and is renamed over its final name only when complete. An
//! interrupted or failed write therefore never leaves a file under the final
//! name, and the temporary file is removed on every error path (including a
//! panic, through `Drop`).

#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The one temporary name: `dir/stem.partial.ext` (`dir/name.partial` for a
/// name without extension). The extension stays last so that tools which
/// pick a format by name still recognise the file, and the `.partial` says
/// what it is.
pub fn partial_path(path: &Path) -> PathBuf {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let name = match path.extension() {
        Some(ext) => {
            let stem = path.file_stem().unwrap_or_default().to_string_lossy();
            format!("{stem}.partial.{}", ext.to_string_lossy())
        }
        None => format!("{name}.partial"),
    };
    path.with_file_name(name)
}

/// A file being written under [`partial_path`] of its final name.
///
/// [`AtomicFile::commit`] syncs it and renames it into place; dropping it
/// uncommitted removes the temporary file.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    /// `None` once committed.
    file: Option<File>,
}

impl AtomicFile {
    /// Creates (or truncates) the temporary file for `path`.
    pub fn create(path: &Path) -> io::Result<AtomicFile> {
        let tmp = partial_path(path);
        let file = File::create(&tmp)?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(file),
        })
    }

    /// The open temporary file.
    pub fn file(&mut self) -> &mut File {
        self.file
            .as_mut()
            .expect("an AtomicFile is open until committed")
    }

    /// Where the data goes until the commit (for error messages).
    pub fn tmp_path(&self) -> &Path {
        &self.tmp
    }

    /// The final name.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Syncs the data, renames the file to its final name and syncs the
    /// directory (where the platform can) so the rename itself is durable.
    /// On an error the temporary file is removed.
    pub fn commit(mut self) -> io::Result<()> {
        let file = self.file.take().expect("an AtomicFile is committed once");
        let result = file
            .sync_all()
            .and_then(|()| std::fs::rename(&self.tmp, &self.path));
        drop(file);
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
            return result;
        }
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            let _ = File::open(dir).and_then(|d| d.sync_all());
        }
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// An anonymous scratch file beside `path` (same file system, so no
/// surprise `/tmp` quota): created under a unique hidden name and unlinked at
/// once, so that nothing is left behind however the process ends. For data
/// a writer must hold until its final order is known (the sparse imposter's
/// per-tensor streams).
pub fn scratch_file(path: &Path) -> io::Result<File> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    loop {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tmp = path.with_file_name(format!(".{name}.scratch.{}.{n}", std::process::id()));
        match std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(file) => {
                // On platforms that refuse to unlink an open file the name
                // stays until exit; the data is still never read as output.
                let _ = std::fs::remove_file(&tmp);
                return Ok(file);
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Why [`write_atomic`] failed: the file system, or the caller's writer.
#[derive(Debug)]
pub enum WriteError<E> {
    /// Creating, syncing or renaming the file (or flushing the buffer).
    Io(io::Error),
    /// The error `write` returned.
    Write(E),
}

/// Writes `path` atomically through a buffered writer: `write` fills it,
/// then the file is committed. On any error nothing is left under either
/// name.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut File>) -> Result<(), E>,
) -> Result<(), WriteError<E>> {
    let mut out = AtomicFile::create(path).map_err(WriteError::Io)?;
    {
        let mut w = BufWriter::with_capacity(1 << 20, out.file());
        write(&mut w).map_err(WriteError::Write)?;
        w.flush().map_err(WriteError::Io)?;
    }
    out.commit().map_err(WriteError::Io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ndfi-atomic-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn partial_names_keep_the_extension_last() {
        assert_eq!(
            partial_path(Path::new("a/b.png")),
            Path::new("a/b.partial.png")
        );
        assert_eq!(
            partial_path(Path::new("x.tar.gz")),
            Path::new("x.tar.partial.gz")
        );
        assert_eq!(partial_path(Path::new("noext")), Path::new("noext.partial"));
    }

    #[test]
    fn commit_renames_and_leaves_no_temporary() {
        let d = scratch("commit");
        let p = d.join("out.bin");
        write_atomic(&p, |w| w.write_all(b"hello")).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"hello");
        assert!(!partial_path(&p).exists());
    }

    #[test]
    fn a_failed_write_leaves_nothing_and_keeps_an_old_file() {
        let d = scratch("fail");
        let p = d.join("out.bin");
        std::fs::write(&p, b"old").unwrap();
        let r = write_atomic(&p, |w| {
            w.write_all(b"new but incomplete")?;
            Err::<(), io::Error>(io::Error::other("disk on fire"))
        });
        assert!(matches!(r, Err(WriteError::Write(_))));
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert!(!partial_path(&p).exists());
    }

    #[test]
    fn dropping_uncommitted_removes_the_temporary() {
        let d = scratch("drop");
        let p = d.join("out.bin");
        let mut f = AtomicFile::create(&p).unwrap();
        f.file().write_all(b"x").unwrap();
        assert!(partial_path(&p).exists());
        drop(f);
        assert!(!partial_path(&p).exists() && !p.exists());
    }

    #[test]
    fn scratch_files_are_usable_and_leave_no_name() {
        use std::io::{Read, Seek};
        let d = scratch("scratch");
        let p = d.join("out.ndf");
        let (mut a, mut b) = (scratch_file(&p).unwrap(), scratch_file(&p).unwrap());
        a.write_all(b"first").unwrap();
        b.write_all(b"second").unwrap();
        a.rewind().unwrap();
        let mut s = String::new();
        a.read_to_string(&mut s).unwrap();
        assert_eq!(s, "first");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0);
    }

    #[test]
    fn a_missing_directory_is_an_io_error() {
        let d = scratch("missing");
        let r = write_atomic(&d.join("no/such/dir.bin"), |_| Ok::<(), io::Error>(()));
        assert!(matches!(r, Err(WriteError::Io(_))));
    }
}
