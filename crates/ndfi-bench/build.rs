//! Records the commit this crate is built from as `NDFI_GIT_COMMIT`, for the
//! `git:` line of the bench report: `git rev-parse --short=12 HEAD`, with
//! `-dirty` when `git status --porcelain` lists changes, or `unknown` where
//! there is no git or no repository (a source tarball). Never fails the build.

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let commit = match git_dir(&manifest) {
        Some(git) => {
            watch(&git);
            describe(&manifest).unwrap_or_else(|| "unknown".into())
        }
        None => "unknown".into(),
    };
    println!("cargo:rustc-env=NDFI_GIT_COMMIT={commit}");
}

/// `HEAD`'s short hash, `-dirty` if the tree has changes; `None` if git
/// cannot be run or answers with an error.
fn describe(dir: &Path) -> Option<String> {
    let hash = git(dir, &["rev-parse", "--short=12", "HEAD"])?;
    let hash = hash.trim();
    if hash.is_empty() {
        return None;
    }
    // No optional locks: a status here must not rewrite the index (which is
    // watched below) or contend with a git command running beside the build.
    let status = git(dir, &["--no-optional-locks", "status", "--porcelain"])?;
    let dirty = if status.trim().is_empty() {
        ""
    } else {
        "-dirty"
    };
    Some(format!("{hash}{dirty}"))
}

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The repository's git directory: the first `.git` walking up from `start`,
/// a directory or a `gitdir: PATH` file (worktrees, submodules).
fn git_dir(start: &Path) -> Option<PathBuf> {
    for dir in start.ancestors() {
        let dot = dir.join(".git");
        if dot.is_dir() {
            return Some(dot);
        }
        if dot.is_file() {
            let text = std::fs::read_to_string(&dot).ok()?;
            let target = text.strip_prefix("gitdir:")?.trim();
            let path = dir.join(target);
            return path.is_dir().then_some(path);
        }
    }
    None
}

/// Reruns the build script when HEAD moves: HEAD itself (a checkout), the
/// ref it names (a commit), or, where that ref is packed, `packed-refs` and
/// the directory the loose ref would be written to; and the index (staging,
/// commits, checkouts), which also refreshes `-dirty`. Only paths that exist
/// are named: cargo reruns a script on every build while one is missing.
fn watch(git: &Path) {
    let head = git.join("HEAD");
    emit(&head);
    emit(&git.join("index"));
    let Some(reference) = std::fs::read_to_string(&head)
        .ok()
        .and_then(|h| h.strip_prefix("ref:").map(|r| r.trim().to_string()))
    else {
        return; // detached: HEAD holds the hash itself
    };
    // A worktree's refs live in the main repository's git directory.
    let common = std::fs::read_to_string(git.join("commondir"))
        .ok()
        .map(|c| git.join(c.trim()))
        .unwrap_or_else(|| git.to_path_buf());
    let loose = [git, common.as_path()]
        .iter()
        .map(|d| d.join(&reference))
        .find(|p| p.is_file());
    match loose {
        Some(path) => emit(&path),
        None => {
            emit(&common.join("packed-refs"));
            // The next commit writes the ref as a loose file here.
            if let Some(parent) = common.join(&reference).parent() {
                emit(parent);
            }
        }
    }
}

fn emit(path: &Path) {
    if path.exists() {
        println!("cargo:rerun-if-changed={}", path.display());
    }
}
