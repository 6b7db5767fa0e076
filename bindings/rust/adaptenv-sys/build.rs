//! Finds or builds the adaptenv C library and tells cargo how to link it.
//!
//! In order (see the crate documentation):
//! 1. `ADAPTENV_PREFIX=DIR`: an installed copy under DIR (dynamic; `ADAPTENV_STATIC=1`: static).
//! 2. `ADAPTENV_PKG_CONFIG=1`: `pkg-config adaptenv` (`ADAPTENV_STATIC=1`: `--static`).
//! 3. Otherwise: the repository's own CMake project (two levels above the
//!    Cargo workspace, or `ADAPTENV_SOURCE_DIR`), built in Release with tests,
//!    benchmarks and examples off, installed into OUT_DIR and linked statically
//!    (dynamically with the `exr` feature, since adaptenv_exr is a shared
//!    library that links the shared core).
//!
//! The bindings themselves are not generated here: src/bindings.rs is checked
//! in, so building this crate never needs libclang.

use std::env;
use std::path::{Path, PathBuf};

fn flag(name: &str) -> bool {
    env::var(name).map(|v| !v.is_empty() && v != "0").unwrap_or(false)
}

fn main() {
    for var in ["ADAPTENV_PREFIX", "ADAPTENV_PKG_CONFIG", "ADAPTENV_STATIC", "ADAPTENV_SOURCE_DIR"] {
        println!("cargo:rerun-if-env-changed={var}");
    }
    let exr = env::var_os("CARGO_FEATURE_EXR").is_some();
    let want_static = flag("ADAPTENV_STATIC");
    if exr && want_static {
        println!(
            "cargo:warning=ADAPTENV_STATIC is ignored with the `exr` feature: adaptenv_exr is a \
             shared library linked against the shared core"
        );
    }
    let link_static = want_static && !exr;

    if let Some(prefix) = env::var_os("ADAPTENV_PREFIX") {
        link_installed(Path::new(&prefix), link_static, exr);
    } else if flag("ADAPTENV_PKG_CONFIG") {
        link_pkg_config(link_static, exr);
    } else {
        build_with_cmake(exr);
    }
}

/// Libraries the static core needs (its .pc file's Libs.private).
fn link_static_deps() {
    println!("cargo:rustc-link-lib=pthread");
    println!("cargo:rustc-link-lib=m");
}

fn emit_links(lib_dir: &Path, link_static: bool, exr: bool) {
    println!("cargo:rustc-link-search=native={}", lib_dir.display());
    if exr {
        println!("cargo:rustc-link-lib=dylib=adaptenv_exr");
    }
    if link_static {
        println!("cargo:rustc-link-lib=static=adaptenv");
        link_static_deps();
    } else {
        println!("cargo:rustc-link-lib=dylib=adaptenv");
    }
}

fn has_library(dir: &Path, link_static: bool) -> bool {
    let name = if link_static { "libadaptenv.a" } else { "libadaptenv.so" };
    dir.join(name).exists() || (!link_static && dir.join("libadaptenv.dylib").exists())
}

fn link_installed(prefix: &Path, link_static: bool, exr: bool) {
    let mut candidates = vec![prefix.join("lib"), prefix.join("lib64")];
    if let (Ok(arch), Ok(os)) = (env::var("CARGO_CFG_TARGET_ARCH"), env::var("CARGO_CFG_TARGET_OS")) {
        // Debian's multiarch directory (GNUInstallDirs with prefix /usr).
        let env_suffix = env::var("CARGO_CFG_TARGET_ENV").unwrap_or_default();
        candidates.push(prefix.join("lib").join(format!("{arch}-{os}-{env_suffix}")));
    }
    let lib_dir = candidates
        .iter()
        .find(|d| has_library(d, link_static))
        .unwrap_or_else(|| {
            panic!(
                "ADAPTENV_PREFIX={}: no {} in lib/, lib64/ or lib/<multiarch>/ (install adaptenv \
                 there with `cmake --install BUILD --prefix DIR`)",
                prefix.display(),
                if link_static { "libadaptenv.a" } else { "libadaptenv.so" }
            )
        })
        .clone();
    if exr && !lib_dir.join("libadaptenv_exr.so").exists() {
        panic!(
            "the `exr` feature needs libadaptenv_exr.so, which is not in {} (adaptenv was built \
             without OpenEXR)",
            lib_dir.display()
        );
    }
    emit_links(&lib_dir, link_static, exr);
    println!("cargo:include={}", prefix.join("include").display());
    println!("cargo:rerun-if-changed={}", lib_dir.display());
}

fn link_pkg_config(link_static: bool, exr: bool) {
    let lib = pkg_config::Config::new()
        .atleast_version("0.1.0")
        .statik(link_static)
        .probe("adaptenv")
        .unwrap_or_else(|e| panic!("ADAPTENV_PKG_CONFIG=1: pkg-config could not find adaptenv: {e}"));
    if exr {
        // There is no adaptenv_exr.pc: it lies beside the core.
        for dir in &lib.link_paths {
            println!("cargo:rustc-link-search=native={}", dir.display());
        }
        println!("cargo:rustc-link-lib=dylib=adaptenv_exr");
    }
    if let Some(dir) = lib.include_paths.first() {
        println!("cargo:include={}", dir.display());
    }
}

fn build_with_cmake(exr: bool) {
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let root = env::var_os("ADAPTENV_SOURCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.join("..").join("..").join(".."));
    if !root.join("CMakeLists.txt").is_file() || !root.join("include/adaptenv/adaptenv.h").is_file() {
        panic!(
            "adaptenv's CMake project is not at {} (this crate builds it from the repository it \
             lives in). Set ADAPTENV_SOURCE_DIR to a checkout, ADAPTENV_PREFIX to an installed \
             copy, or ADAPTENV_PKG_CONFIG=1.",
            root.display()
        );
    }
    for path in ["CMakeLists.txt", "lib", "include", "cmake"] {
        println!("cargo:rerun-if-changed={}", root.join(path).display());
    }

    let dst = cmake::Config::new(&root)
        // The C library is not what a Rust debug build debugs: always optimise it.
        .profile("Release")
        .define("AE_BUILD_TESTS", "OFF")
        .define("AE_BUILD_BENCH", "OFF")
        .define("AE_BUILD_EXAMPLES", "OFF")
        .define("AE_WITH_OPENEXR", if exr { "ON" } else { "OFF" })
        .define("AE_SANITIZE", "OFF")
        .define("AE_TSAN", "OFF")
        .define("AE_WERROR", "OFF")
        .define("CMAKE_INSTALL_LIBDIR", "lib")
        .build();
    let lib_dir = dst.join("lib");
    if exr && !lib_dir.join("libadaptenv_exr.so").exists() {
        panic!(
            "the `exr` feature needs adaptenv_exr, which CMake did not build: OpenEXR was not \
             found (Debian: libopenexr-dev)"
        );
    }
    emit_links(&lib_dir, !exr, exr);
    println!("cargo:include={}", dst.join("include").display());
    println!("cargo:root={}", dst.display());
}
