//! Prerequisites of the test suite: a Vulkan loader, a device (Mesa's lavapipe on
//! machines without a GPU) and the Khronos validation layer.
//!
//! Detection looks for the loader library and the ICD and layer manifests in the
//! standard search paths (or `VK_DRIVER_FILES` / `VK_ICD_FILENAMES` /
//! `VK_LAYER_PATH`). Where something is missing and we run as root on Debian or
//! Ubuntu, the packages are installed (saying so); otherwise the missing packages are
//! named. With `CI=true` anything still missing fails the run: tests never skip silently.

use std::path::Path;
use std::process::Command;

use anyhow::{Result, bail};

const PACKAGES: [&str; 3] = [
    "mesa-vulkan-drivers",
    "libvulkan1",
    "vulkan-validationlayers",
];

#[derive(Debug, Default)]
struct Found {
    loader: bool,
    icd: bool,
    layer: bool,
}

impl Found {
    fn complete(&self) -> bool {
        self.loader && self.icd && self.layer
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

fn detect() -> Found {
    let loader = [
        "/usr/lib/x86_64-linux-gnu/libvulkan.so.1",
        "/usr/lib/aarch64-linux-gnu/libvulkan.so.1",
        "/usr/lib/libvulkan.so.1",
        "/usr/lib64/libvulkan.so.1",
        "/usr/local/lib/libvulkan.so.1",
    ]
    .iter()
    .any(|p| Path::new(p).exists());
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
    Found { loader, icd, layer }
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| o.stdout.trim_ascii() == b"0")
        .unwrap_or(false)
}

/// Makes the Vulkan prerequisites present, or explains what is missing.
pub(crate) fn ensure_vulkan() -> Result<()> {
    let found = detect();
    if found.complete() {
        eprintln!("xtask: Vulkan loader, driver and validation layer present");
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
        eprintln!("xtask: Vulkan prerequisites now present");
        return Ok(());
    }
    if ci {
        bail!("CI=true and still missing: {}", found.missing().join("; "));
    }
    eprintln!(
        "xtask: warning: continuing without {}; tests that need Vulkan will fail",
        found.missing().join("; ")
    );
    Ok(())
}
