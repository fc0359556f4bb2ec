//! The Python package (crates/ndfi-py) under pytest: its tests compare
//! `ndfi.render`, `ndfi.bake` and `Imposter.shade` with this crate's `ndfi`
//! binary, so they run here, where cargo has just built both the binary
//! and (as a dev-dependency) the package's native module.
//!
//! The module is loaded from a scratch package directory: the package's
//! Python files plus a link to the freshly built `lib_ndfi.so` as
//! `_ndfi.so`, which is what `pip install ./crates/ndfi-py` installs.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The interpreter: `NDFI_PYTHON` (`.ci/run`'s venv), else `python3` if it
/// has numpy and pytest. Outside CI a missing one skips with a note; in CI
/// it fails, never a silent pass.
fn python() -> Option<String> {
    if let Ok(p) = std::env::var("NDFI_PYTHON") {
        return Some(p);
    }
    let ok = Command::new("python3")
        .args(["-c", "import numpy, pytest"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some("python3".into());
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must provide python with numpy and pytest (NDFI_PYTHON); see .ci/run"
    );
    eprintln!("SKIPPED: no python with numpy and pytest (set NDFI_PYTHON)");
    None
}

/// The native module cargo built for this test run.
fn native_module() -> PathBuf {
    // Test binaries live in target/<profile>/deps, beside the dependency's
    // cdylib.
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    let so = deps.join("lib_ndfi.so");
    assert!(
        so.exists(),
        "{} is missing: cargo builds it as ndfi-cli's dev-dependency",
        so.display()
    );
    so
}

/// `pkg/ndfi/`: the package's Python files and a link to the module.
fn package_dir(so: &Path) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-py-package");
    let _ = std::fs::remove_dir_all(&root);
    let pkg = root.join("ndfi");
    std::fs::create_dir_all(&pkg).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../ndfi-py/python/ndfi");
    for e in std::fs::read_dir(&src).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), pkg.join(e.file_name())).unwrap();
        }
    }
    std::os::unix::fs::symlink(so, pkg.join("_ndfi.so")).unwrap();
    root
}

#[test]
fn pytest_passes() {
    let Some(py) = python() else { return };
    let root = package_dir(&native_module());
    let tests = Path::new(env!("CARGO_MANIFEST_DIR")).join("../ndfi-py/tests");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    let scratch = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-py-tests");
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    let out = Command::new(&py)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs"])
        .arg(&tests)
        .arg("--basetemp")
        .arg(&scratch)
        .env("PYTHONPATH", &root)
        .env("NDFI_BIN", env!("CARGO_BIN_EXE_ndfi"))
        .env("NDFI_DATA", &data)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("run pytest");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "pytest failed:\n{text}");
    // A skipped test is not a pass (pytest's -rs lists them).
    assert!(!text.contains("skipped"), "pytest skipped tests:\n{text}");
}
