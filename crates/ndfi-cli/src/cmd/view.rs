use std::ffi::OsString;
use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context, Result};

/// Everything after `view` goes to the desktop viewer unchanged
/// (`ndfi view --help` shows the viewer's own help).
#[derive(clap::Args)]
pub struct Args {
    #[arg(
        trailing_var_arg = true,
        allow_hyphen_values = true,
        value_name = "IMP.ndf|DATA [OPTIONS]"
    )]
    pub args: Vec<OsString>,
}

/// The viewer is a separate binary so that no GUI crate enters the CLI's
/// dependency tree; look for it beside this executable, then on PATH.
fn viewer() -> PathBuf {
    let name = format!("ndfi-viewer{}", std::env::consts::EXE_SUFFIX);
    std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join(&name)))
        .filter(|p| p.is_file())
        .unwrap_or_else(|| PathBuf::from(name))
}

pub fn run(args: Args) -> Result<()> {
    let exe = viewer();
    let status = Command::new(&exe).args(&args.args).status().with_context(|| {
        format!(
            "cannot start the viewer `{}` (install it with `cargo install --path crates/ndfi-viewer`)",
            exe.display()
        )
    })?;
    if !status.success() {
        bail!("the viewer exited with {status}");
    }
    Ok(())
}
