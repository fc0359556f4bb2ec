//! Mapping a file into memory: the one `memmap2` call of the workspace, and
//! with it the one argument for why it is sound enough.
//!
//! It lives here because the two crates that map files both already depend
//! on `memmap2` and one on the other: ndfi-particles (large particle files)
//! and ndfi-ndf (imposters and effective-BRDF tables), which depends on
//! ndfi-particles. ndfi-math, below both, is dependency-free and is used by
//! every crate, light ones included; it should not carry a memory-map
//! dependency that only these two need.

use std::path::Path;

pub use memmap2::Mmap;

/// Opens `path` and maps the whole file read-only. Errors are those of
/// opening or mapping it.
///
/// A mapped file is only as stable as the file: another process that
/// truncates or rewrites it in place while it is mapped changes the bytes
/// under the reader (or faults it). Nothing here can guard against that;
/// code that must read a file being rewritten in place should copy it
/// instead. ndfi itself never does so: it writes every file through
/// `ndfi_atomic` to a temporary sibling renamed over the final name, which
/// leaves the inode behind an existing map untouched.
pub fn map_file(path: &Path) -> std::io::Result<Mmap> {
    let file = std::fs::File::open(path)?;
    // SAFETY: the map is read-only and we never write through it. The one
    // hazard, the file changing underneath while mapped, is the caller's
    // contract above: ndfi replaces files by rename, never in place, and a
    // foreign process truncating a file it is reading is outside what any
    // reader can guard.
    unsafe { Mmap::map(&file) }
}
