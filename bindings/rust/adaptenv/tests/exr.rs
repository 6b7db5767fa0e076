//! EnvMap::load_exr (feature `exr`: `cargo test --features adaptenv/exr`).
#![cfg(feature = "exr")]

use adaptenv::{EnvMap, EnvMapOptions, Status};

#[test]
fn missing_and_broken_files() {
    let dir = std::env::temp_dir().join(format!("adaptenv-rs-exr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.exr");
    let e = EnvMap::load_exr(&missing, &EnvMapOptions::new()).unwrap_err();
    assert_eq!(e.status(), Status::Io);
    assert!(e.message().contains("missing.exr"), "{e}");
    let broken = dir.join("broken.exr");
    std::fs::write(&broken, b"this is not an OpenEXR file").unwrap();
    let e = EnvMap::load_exr(&broken, &EnvMapOptions::new()).unwrap_err();
    assert_eq!(e.status(), Status::CorruptData);
    std::fs::remove_dir_all(&dir).unwrap();
}
