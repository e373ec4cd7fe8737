//! MuJoCo 3.17.0 from the PyPI wheel `mujoco==3.17.0`.
//!
//! The wheel is the one source of MuJoCo's shared library that this project's machines reach.
//! We pin the exact wheel (CPython 3.11, manylinux 2.28, x86_64) so that its hash is fixed,
//! download it with pip, check it, and unpack only `mujoco/libmujoco.so.3.17.0`.

use std::fs;
use std::io::{self, Read};
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use sha2::{Digest, Sha256};

pub const MUJOCO_VERSION: &str = "3.17.0";
const WHEEL: &str = "mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl";
const WHEEL_SHA256: &str = "d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874";
const LIB_IN_WHEEL: &str = "mujoco/libmujoco.so.3.17.0";
const LIB_NAME: &str = "libmujoco.so.3.17.0";
const LIB_SHA256: &str = "23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad";

pub fn workspace_root() -> PathBuf {
    // xtask/ lives one level below the workspace root.
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask has a parent").to_path_buf()
}

/// The folder `MUJOCO_DYNAMIC_LINK_DIR` points at (see `.cargo/config.toml`).
pub fn lib_dir() -> PathBuf {
    workspace_root().join(".deps/mujoco/lib")
}

/// The wheel itself, for Python environments that want the same MuJoCo.
pub fn wheel_path() -> PathBuf {
    workspace_root().join(".deps/wheels").join(WHEEL)
}

/// Make `.deps/mujoco/lib/libmujoco.so` exist and be MuJoCo 3.17.0. Returns the lib folder.
pub fn run() -> Result<PathBuf> {
    let dir = lib_dir();
    let lib = dir.join(LIB_NAME);
    if lib.is_file() && sha256_file(&lib)? == LIB_SHA256 {
        link_unversioned(&dir)?;
        return Ok(dir);
    }
    let wheel = fetch_wheel()?;
    fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    extract_lib(&wheel, &lib)?;
    let got = sha256_file(&lib)?;
    if got != LIB_SHA256 {
        fs::remove_file(&lib).ok();
        bail!(
            "{LIB_NAME} from {WHEEL} has sha256 {got}, expected {LIB_SHA256}; \
             delete .deps/ and run `cargo xtask setup` again"
        );
    }
    link_unversioned(&dir)?;
    eprintln!("xtask setup: MuJoCo {MUJOCO_VERSION} ready in {}", dir.display());
    Ok(dir)
}

/// Download the pinned wheel with pip unless a verified copy is already there.
fn fetch_wheel() -> Result<PathBuf> {
    let wheel = wheel_path();
    if wheel.is_file() && sha256_file(&wheel)? == WHEEL_SHA256 {
        return Ok(wheel);
    }
    let dest = wheel.parent().expect("wheel path has a parent");
    fs::create_dir_all(dest)?;
    let python = find_python()?;
    eprintln!("xtask setup: downloading {WHEEL} with pip ...");
    let status = Command::new(&python)
        .args(["-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:"])
        .args(["--python-version", "3.11", "--implementation", "cp", "--abi", "cp311"])
        .args(["--platform", "manylinux_2_28_x86_64"])
        .arg("--dest")
        .arg(dest)
        .arg(format!("mujoco=={MUJOCO_VERSION}"))
        .status()
        .with_context(|| format!("could not start `{python} -m pip`"))?;
    if !status.success() {
        bail!(
            "pip could not download mujoco=={MUJOCO_VERSION} ({status}); \
             check that PyPI is reachable and `{python} -m pip --version` works"
        );
    }
    if !wheel.is_file() {
        bail!("pip finished but {} is missing", wheel.display());
    }
    let got = sha256_file(&wheel)?;
    if got != WHEEL_SHA256 {
        fs::remove_file(&wheel).ok();
        bail!("{WHEEL} has sha256 {got}, expected {WHEEL_SHA256}: refusing to use it");
    }
    Ok(wheel)
}

/// `python3` (or `python`) that has pip.
fn find_python() -> Result<String> {
    for candidate in ["python3", "python"] {
        let ok = Command::new(candidate)
            .args(["-m", "pip", "--version"])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Ok(candidate.to_string());
        }
    }
    bail!(
        "setup needs Python 3 with pip to fetch MuJoCo from PyPI: \
         install python3 and python3-pip (e.g. `apt-get install python3-pip`) and run it again"
    )
}

fn extract_lib(wheel: &Path, out: &Path) -> Result<()> {
    let file = fs::File::open(wheel).with_context(|| format!("cannot open {}", wheel.display()))?;
    let mut zip = zip::ZipArchive::new(file).with_context(|| format!("{} is not a zip", wheel.display()))?;
    let mut entry = zip
        .by_name(LIB_IN_WHEEL)
        .with_context(|| format!("{} has no {LIB_IN_WHEEL}", wheel.display()))?;
    let tmp = out.with_extension("part");
    let mut dst = fs::File::create(&tmp)?;
    io::copy(&mut entry, &mut dst)?;
    drop(dst);
    fs::rename(&tmp, out)?;
    Ok(())
}

/// `libmujoco.so -> libmujoco.so.3.17.0`, the name the linker looks for.
fn link_unversioned(dir: &Path) -> Result<()> {
    let link = dir.join("libmujoco.so");
    if fs::read_link(&link).is_ok_and(|t| t == Path::new(LIB_NAME)) {
        return Ok(());
    }
    let _ = fs::remove_file(&link);
    std::os::unix::fs::symlink(LIB_NAME, &link)
        .with_context(|| format!("cannot create {}", link.display()))
}

fn sha256_file(path: &Path) -> Result<String> {
    let mut file = fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hasher.finalize().iter().map(|b| format!("{b:02x}")).collect())
}
