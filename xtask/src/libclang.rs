//! libclang for `bindgen`: the `fmi` crate (the Rust master's FMU importer) generates its FMI
//! bindings at build time through `fmi-sys`, which needs `libclang.so` and clang's builtin
//! headers (`stddef.h`). Debian ships them as `libclang1-14` and `libclang-common-14-dev`;
//! setup installs those when no libclang is found (as root, or through `sudo -n`).

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

use crate::apt;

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
    if !apt::install(&PACKAGES) {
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
