//! Compiles the ruckig C++ core (without its cloud client) and dgv's C shim over it.
//!
//! The sources come from the `ruckig` crate (a build-dependency, so cargo downloads and
//! unpacks it reproducibly, offline from the lock file); `DGV_RUCKIG_SRC` overrides the
//! location.

use std::path::PathBuf;
use std::process::Command;

const RUCKIG_VERSION: &str = "0.19.4";

/// The unpacked crate in cargo's registry cache (cargo unpacked it for the build-dependency).
fn from_registry() -> Option<PathBuf> {
    let home = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))?;
    std::fs::read_dir(home.join("registry/src"))
        .ok()?
        .flatten()
        .map(|index| index.path().join(format!("ruckig-{RUCKIG_VERSION}")))
        .find(|dir| dir.join("include/ruckig/ruckig.hpp").is_file())
}

fn ruckig_source_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("DGV_RUCKIG_SRC") {
        return PathBuf::from(dir);
    }
    from_metadata()
        .or_else(from_registry)
        .unwrap_or_else(|| panic!("ruckig {RUCKIG_VERSION} sources not found; set DGV_RUCKIG_SRC"))
}

/// Asks cargo where the build-dependency was unpacked (works with vendored sources too).
fn from_metadata() -> Option<PathBuf> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").ok()?).join("Cargo.toml");
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--offline",
            "--filter-platform",
        ])
        .arg(std::env::var("TARGET").ok()?)
        .arg("--manifest-path")
        .arg(&manifest)
        .output()
        .ok()?;
    if !out.status.success() {
        // Offline metadata needs every package of the workspace, dev-dependencies included,
        // which a plain `cargo build` does not download.
        return None;
    }
    let text = String::from_utf8(out.stdout).ok()?;
    // Find `"name":"ruckig","version":"0.19.4"` … `"manifest_path":"…"` without a JSON parser
    // (build scripts should stay dependency-light).
    let needle = format!("\"name\":\"ruckig\",\"version\":\"{RUCKIG_VERSION}\"");
    let rest = &text[text.find(&needle)?..];
    let key = "\"manifest_path\":\"";
    let at = rest.find(key)? + key.len();
    let end = rest[at..].find('"')?;
    Some(PathBuf::from(&rest[at..at + end]).parent()?.to_owned())
}

fn main() {
    let src = ruckig_source_dir();
    let sources = [
        "brake.cpp",
        "position_first_step1.cpp",
        "position_first_step2.cpp",
        "position_second_step1.cpp",
        "position_second_step2.cpp",
        "position_third_step1.cpp",
        "position_third_step2.cpp",
        "velocity_second_step1.cpp",
        "velocity_second_step2.cpp",
        "velocity_third_step1.cpp",
        "velocity_third_step2.cpp",
    ];
    let mut build = cc::Build::new();
    build
        .cpp(true)
        .std("c++20")
        .include(src.join("include"))
        .flag_if_supported("-Wno-unused-parameter")
        .warnings(false);
    for file in sources {
        build.file(src.join("src/ruckig").join(file));
    }
    build.file("cpp/ruckig_shim.cpp");
    build.compile("dgv_ruckig");
    println!("cargo:rerun-if-changed=cpp/ruckig_shim.cpp");
    println!("cargo:rerun-if-env-changed=DGV_RUCKIG_SRC");
}
