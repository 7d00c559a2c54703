//! Prerequisites of the test suite: a Vulkan loader, a device (Mesa's lavapipe on
//! machines without a GPU) and the Khronos validation layer; and for `irv view`'s window
//! test, a virtual X server (Xvfb) and the X11 libraries winit loads at run time.
//!
//! Detection looks for the loader library and the ICD and layer manifests in the
//! standard search paths (or `VK_DRIVER_FILES` / `VK_ICD_FILENAMES` /
//! `VK_LAYER_PATH`). Where something is missing and we run as root on Debian or
//! Ubuntu, the packages are installed (saying so); otherwise the missing packages are
//! named. With `CI=true` anything still missing fails the run: tests never skip silently.

use std::path::Path;
use std::process::Command;

use anyhow::{Result, bail};

const PACKAGES: [&str; 7] = [
    "mesa-vulkan-drivers",
    "libvulkan1",
    "vulkan-validationlayers",
    "xvfb",
    "libxkbcommon-x11-0",
    "libxcursor1",
    "libxrandr2",
];

/// The libraries winit's X11 back end opens (besides libX11, which Xvfb brings).
const X11_LIBS: [&str; 4] = [
    "libxkbcommon-x11.so.0",
    "libXcursor.so.1",
    "libXrandr.so.2",
    "libXi.so.6",
];

#[derive(Debug, Default)]
struct Found {
    loader: bool,
    icd: bool,
    layer: bool,
    xvfb: bool,
    x11_libs: bool,
}

impl Found {
    fn complete(&self) -> bool {
        self.loader && self.icd && self.layer && self.xvfb && self.x11_libs
    }

    fn missing(&self) -> Vec<&'static str> {
        let mut m = Vec::new();
        if !self.loader {
            m.push("the Vulkan loader (libvulkan.so.1)");
        }
        if !self.icd {
            m.push("a Vulkan driver (ICD manifest, e.g. Mesa's lavapipe)");
        }
        if !self.layer {
            m.push("the Khronos validation layer (VkLayer_khronos_validation)");
        }
        if !self.xvfb {
            m.push("a virtual X server (Xvfb)");
        }
        if !self.x11_libs {
            m.push("the X11 libraries a window needs (xkbcommon-x11, Xcursor, Xrandr, Xi)");
        }
        m
    }
}

fn manifest_dirs(sub: &str) -> Vec<String> {
    let mut dirs = vec![
        format!("/usr/share/vulkan/{sub}"),
        format!("/usr/local/share/vulkan/{sub}"),
        format!("/etc/vulkan/{sub}"),
    ];
    if let Ok(home) = std::env::var("HOME") {
        dirs.push(format!("{home}/.local/share/vulkan/{sub}"));
    }
    dirs
}

fn any_json(dir: &str, name_contains: &str) -> bool {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten().any(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.ends_with(".json") && n.contains(name_contains)
            })
        })
        .unwrap_or(false)
}

const LIB_DIRS: [&str; 7] = [
    "/usr/lib/x86_64-linux-gnu",
    "/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/lib/aarch64-linux-gnu",
    "/usr/lib",
    "/usr/lib64",
    "/usr/local/lib",
];

fn has_library(name: &str) -> bool {
    LIB_DIRS.iter().any(|d| Path::new(d).join(name).exists())
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join(program).is_file()))
}

fn detect() -> Found {
    let loader = has_library("libvulkan.so.1");
    let icd_env = ["VK_DRIVER_FILES", "VK_ICD_FILENAMES"].iter().any(|v| {
        std::env::var(v)
            .map(|s| s.split(':').any(|p| Path::new(p).exists()))
            .unwrap_or(false)
    });
    let icd = icd_env || manifest_dirs("icd.d").iter().any(|d| any_json(d, ""));
    let layer_env = std::env::var("VK_LAYER_PATH")
        .map(|s| s.split(':').any(|d| any_json(d, "khronos_validation")))
        .unwrap_or(false);
    let layer = layer_env
        || manifest_dirs("explicit_layer.d")
            .iter()
            .any(|d| any_json(d, "khronos_validation"));
    Found {
        loader,
        icd,
        layer,
        xvfb: on_path("Xvfb"),
        x11_libs: X11_LIBS.iter().all(|l| has_library(l)),
    }
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| o.stdout.trim_ascii() == b"0")
        .unwrap_or(false)
}

/// Makes the prerequisites present, or explains what is missing.
pub(crate) fn ensure() -> Result<()> {
    let found = detect();
    if found.complete() {
        eprintln!("xtask: Vulkan loader, driver, validation layer and Xvfb present");
        return Ok(());
    }
    let ci = std::env::var("CI")
        .map(|v| v == "true" || v == "1")
        .unwrap_or(false);
    let debian = Path::new("/etc/debian_version").exists();
    eprintln!("xtask: missing: {}", found.missing().join("; "));
    if debian && is_root() {
        eprintln!("xtask: installing {} with apt-get", PACKAGES.join(" "));
        let installed = crate::run(
            Command::new("apt-get")
                .args(["install", "-y", "--no-install-recommends", "-q"])
                .args(PACKAGES)
                .env("DEBIAN_FRONTEND", "noninteractive"),
        );
        if installed.is_err() {
            // A fresh machine may have empty package lists.
            crate::run(Command::new("apt-get").args(["update", "-q"]))?;
            crate::run(
                Command::new("apt-get")
                    .args(["install", "-y", "--no-install-recommends", "-q"])
                    .args(PACKAGES)
                    .env("DEBIAN_FRONTEND", "noninteractive"),
            )?;
        }
    } else {
        eprintln!(
            "xtask: install them with your package manager (Debian/Ubuntu: sudo apt-get install {})",
            PACKAGES.join(" ")
        );
    }
    let found = detect();
    if found.complete() {
        eprintln!("xtask: prerequisites now present");
        return Ok(());
    }
    if ci {
        bail!("CI=true and still missing: {}", found.missing().join("; "));
    }
    eprintln!(
        "xtask: warning: continuing without {}; tests that need them will fail",
        found.missing().join("; ")
    );
    Ok(())
}

/// Installs Debian `package` when `present()` says it is missing and this is a Debian
/// machine where we are root; then fails with how to install it if it is still missing.
/// For what one command needs (the plots' font, the Embree library), not the tests.
pub(crate) fn ensure_package(present: impl Fn() -> bool, package: &str, why: &str) -> Result<()> {
    if present() {
        return Ok(());
    }
    if Path::new("/etc/debian_version").exists() && is_root() {
        eprintln!("xtask: installing {package} for {why}");
        let install = || {
            crate::run(
                Command::new("apt-get")
                    .args(["install", "-y", "--no-install-recommends", "-q", package])
                    .env("DEBIAN_FRONTEND", "noninteractive"),
            )
        };
        if install().is_err() {
            // A fresh machine may have empty package lists.
            crate::run(Command::new("apt-get").args(["update", "-q"]))?;
            install()?;
        }
    }
    if !present() {
        bail!("{why} needs {package} (Debian/Ubuntu: sudo apt-get install {package})");
    }
    Ok(())
}

/// Whether the Embree 3 library is installed (for `cargo xtask bench embree`).
pub(crate) fn has_embree() -> bool {
    has_library("libembree3.so")
}

/// Valgrind, for `cargo xtask bench instructions`.
pub(crate) fn has_valgrind() -> bool {
    on_path("valgrind")
}
