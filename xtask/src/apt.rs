//! Debian packages for setup: installed as root, or through `sudo -n`, with one
//! `apt-get update` and a retry when the first install fails (a fresh machine's package lists
//! may be missing or stale).

use std::process::Command;

/// Whether Debian package `name` is installed.
pub fn installed(name: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", name])
        .output()
        .is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).ends_with("install ok installed"))
}

/// Install `packages` with apt-get; whether it succeeded.
pub fn install(packages: &[&str]) -> bool {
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
    let install = || {
        let mut args = vec!["install", "-y", "-q", "--no-install-recommends"];
        args.extend(packages);
        apt(&args)
    };
    install() || (apt(&["update", "-q"]) && install())
}
