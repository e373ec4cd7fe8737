//! What `parcel-lift run --video/--frames` needs from the system: EGL with Mesa's software
//! renderer (llvmpipe; no GPU, no X server) for MuJoCo's offscreen rendering, and `ffmpeg`
//! (with `ffprobe`) to encode and check H.264 video. Setup installs the Debian packages that
//! are missing (as root, or through `sudo -n`), as it does libclang.

use anyhow::{Result, bail};

use crate::apt;

/// The EGL loader, Mesa's EGL vendor, Mesa's DRI drivers (llvmpipe), and ffmpeg.
pub const PACKAGES: [&str; 4] = ["libegl1", "libegl-mesa0", "libgl1-mesa-dri", "ffmpeg"];

/// Install the packages of [`PACKAGES`] that are missing.
pub fn run() -> Result<()> {
    let missing: Vec<&str> = PACKAGES.into_iter().filter(|p| !apt::installed(p)).collect();
    if missing.is_empty() {
        return Ok(());
    }
    eprintln!("xtask setup: offscreen rendering and video need {}; installing", missing.join(" "));
    if !apt::install(&missing) {
        bail!("could not install {} with apt-get; install them yourself and run `cargo xtask setup` again", missing.join(" "));
    }
    Ok(())
}
