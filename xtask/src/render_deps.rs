//! What `parcel-lift run --video/--frames` needs from the system: EGL with Mesa's software
//! renderer (llvmpipe; no GPU, no X server) for MuJoCo's offscreen rendering, and `ffmpeg`
//! (with `ffprobe`) to encode and check H.264 video. Setup installs the Debian packages that
//! are missing (as root, or through `sudo -n`), as it does libclang.

use std::process::Command;

use anyhow::{Result, bail};

/// The EGL loader, Mesa's EGL vendor, Mesa's DRI drivers (llvmpipe), and ffmpeg.
pub const PACKAGES: [&str; 4] = ["libegl1", "libegl-mesa0", "libgl1-mesa-dri", "ffmpeg"];

/// Whether Debian package `name` is installed.
fn installed(name: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", name])
        .output()
        .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).ends_with("install ok installed"))
}

/// Install the packages of [`PACKAGES`] that are missing.
pub fn run() -> Result<()> {
    let missing: Vec<&str> = PACKAGES.into_iter().filter(|p| !installed(p)).collect();
    if missing.is_empty() {
        return Ok(());
    }
    eprintln!("xtask setup: offscreen rendering and video need {}; installing", missing.join(" "));
    let is_root = Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0"));
    let apt = |args: &[&str]| {
        let mut cmd = if is_root {
            Command::new("apt-get")
        } else {
            let mut c = Command::new("sudo");
            c.args(["-n", "apt-get"]);
            c
        };
        cmd.env("DEBIAN_FRONTEND", "noninteractive").args(args).status().is_ok_and(|s| s.success())
    };
    let install = |apt: &dyn Fn(&[&str]) -> bool| {
        let mut args = vec!["install", "-y", "-q", "--no-install-recommends"];
        args.extend(&missing);
        apt(&args)
    };
    // The package lists may be missing or stale on a fresh machine: update once and retry.
    if !(install(&apt) || (apt(&["update", "-q"]) && install(&apt))) {
        bail!("could not install {} with apt-get; install them yourself and run `cargo xtask setup` again", missing.join(" "));
    }
    Ok(())
}
