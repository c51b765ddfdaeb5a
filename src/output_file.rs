//! Output files written whole or not at all: the content goes to a temporary file beside the
//! target, which is renamed over it once complete, so an error (a full disk, a killed process)
//! never leaves a file cut mid-row where the old one was.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Tells apart the temporary files of one process.
static SERIAL: AtomicUsize = AtomicUsize::new(0);

/// A file being written: [`Write`] into it, then [`OutputFile::commit`] puts it in place.
/// Dropped without a commit, it removes its temporary file and leaves the target as it was.
///
/// The target is resolved through symlinks (the link stays, its target is replaced); a target
/// that is a device or a pipe (`/dev/null`, `/dev/stdout`) is written directly, as a rename
/// would put a regular file in its place.
///
/// ```
/// use std::io::Write;
/// use mmnarx::output_file::OutputFile;
/// let path = std::env::temp_dir().join(format!("mmnarx-doc-output-{}.txt", std::process::id()));
/// std::fs::write(&path, "old")?;
/// let mut file = OutputFile::create(&path)?;
/// file.write_all(b"new")?;
/// assert_eq!(std::fs::read_to_string(&path)?, "old"); // not in place before the commit
/// file.commit()?;
/// assert_eq!(std::fs::read_to_string(&path)?, "new");
/// let mut dropped = OutputFile::create(&path)?;
/// dropped.write_all(b"cut mid-")?;
/// drop(dropped);
/// assert_eq!(std::fs::read_to_string(&path)?, "new");
/// # std::fs::remove_file(&path)?;
/// # Ok::<(), std::io::Error>(())
/// ```
#[derive(Debug)]
pub struct OutputFile {
    out: BufWriter<File>,
    /// The temporary file and the target it is renamed to; `None` when writing directly.
    rename: Option<(PathBuf, PathBuf)>,
}

impl OutputFile {
    /// Starts writing `path`: creates the temporary file beside its target (or opens a device
    /// or a pipe for writing).
    pub fn create(path: &Path) -> io::Result<Self> {
        let target = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        let existing = std::fs::metadata(&target).ok();
        if existing
            .as_ref()
            .is_some_and(|m| !m.is_file() && !m.is_dir())
        {
            return Ok(OutputFile {
                out: BufWriter::new(File::create(&target)?),
                rename: None,
            });
        }
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let serial = SERIAL.fetch_add(1, Ordering::Relaxed);
        let tmp = target.with_file_name(format!(".{name}.tmp{}-{serial}", std::process::id()));
        let file = File::options().write(true).create_new(true).open(&tmp)?;
        if let Some(m) = existing {
            // the replacement keeps the permissions of what it replaces
            let _ = file.set_permissions(m.permissions());
        }
        Ok(OutputFile {
            out: BufWriter::new(file),
            rename: Some((tmp, target)),
        })
    }

    /// Flushes and syncs the content and renames it over the target.
    pub fn commit(mut self) -> io::Result<()> {
        self.out.flush()?;
        let Some((tmp, target)) = self.rename.take() else {
            return Ok(());
        };
        let placed = self
            .out
            .get_ref()
            .sync_all()
            .and_then(|()| std::fs::rename(&tmp, &target));
        if placed.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        placed
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.out.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl Drop for OutputFile {
    fn drop(&mut self) {
        if let Some((tmp, _)) = self.rename.take() {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// Writes `path` whole or not at all: `write` fills an [`OutputFile`], which is committed if it
/// succeeds.
///
/// ```
/// use std::io::Write;
/// let path = std::env::temp_dir().join(format!("mmnarx-doc-write-{}.txt", std::process::id()));
/// mmnarx::output_file::write(&path, |out| out.write_all(b"a,b\n"))?;
/// assert_eq!(std::fs::read_to_string(&path)?, "a,b\n");
/// # std::fs::remove_file(&path)?;
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn write(path: &Path, write: impl FnOnce(&mut OutputFile) -> io::Result<()>) -> io::Result<()> {
    let mut file = OutputFile::create(path)?;
    write(&mut file)?;
    file.commit()
}
