//! libclang for `bindgen`: the `fmi` crate (the Rust master's FMU importer) generates its FMI
//! bindings at build time through `fmi-sys`, which needs `libclang.so` and clang's builtin
//! headers (`stddef.h`). Debian ships them as `libclang1-14` and `libclang-common-14-dev`;
//! setup installs those when no libclang is found (as root, or through `sudo -n`).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Result, bail};

const PACKAGES: [&str; 2] = ["libclang1-14", "libclang-common-14-dev"];

/// The folders `clang-sys` searches, and a libclang with its builtin headers in one of them.
fn found() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("LIBCLANG_PATH") {
        return Some(PathBuf::from(dir));
    }
    let llvm = std::fs::read_dir("/usr/lib").ok()?.flatten().map(|e| e.path()).filter(|p| {
        p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("llvm-"))
    });
    llvm.map(|p| p.join("lib")).find(|lib| has_libclang(lib) && has_builtin_headers(lib))
}

fn has_libclang(lib: &Path) -> bool {
    std::fs::read_dir(lib).into_iter().flatten().flatten().any(|e| {
        let name = e.file_name();
        let name = name.to_string_lossy();
        (name.starts_with("libclang.so") || name.starts_with("libclang-")) && !name.starts_with("libclang-cpp")
    })
}

/// `<lib>/clang/<version>/include/stddef.h`.
fn has_builtin_headers(lib: &Path) -> bool {
    std::fs::read_dir(lib.join("clang")).into_iter().flatten().flatten().any(|v| v.path().join("include/stddef.h").is_file())
}

/// Make libclang available for `bindgen`, installing Debian's packages if needed.
pub fn run() -> Result<()> {
    if found().is_some() {
        return Ok(());
    }
    eprintln!("xtask setup: no libclang found (needed by bindgen for the `fmi` crate); installing {}", PACKAGES.join(" "));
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
        args.extend(PACKAGES);
        apt(&args)
    };
    // The package lists may be missing or stale on a fresh machine: update once and retry.
    if !install(&apt) && !(apt(&["update", "-q"]) && install(&apt)) {
        bail!(
            "could not install {} with apt-get; install libclang yourself (or set LIBCLANG_PATH to a folder \
             holding libclang.so) and run `cargo xtask setup` again",
            PACKAGES.join(" ")
        );
    }
    if found().is_none() {
        bail!("{} are installed but no libclang.so with builtin headers is under /usr/lib/llvm-*/lib", PACKAGES.join(" "));
    }
    Ok(())
}
