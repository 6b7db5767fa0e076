//! Regenerates src/bindings.rs from the public headers with bindgen and
//! compares it with the checked-in copy.
//!
//! - `ADAPTENV_BLESS=1 cargo test -p adaptenv-sys --test bindings_up_to_date`
//!   rewrites src/bindings.rs after a header change.
//! - Without libclang (Debian: `libclang-dev`) the test is skipped with a
//!   message, unless `ADAPTENV_REQUIRE_BINDGEN=1` (set by scripts/test.sh, so
//!   CI always runs it), where a missing libclang fails it.

include!("../bindgen_builder.rs");

use std::path::PathBuf;

fn flag(name: &str) -> bool {
    std::env::var(name).map(|v| !v.is_empty() && v != "0").unwrap_or(false)
}

#[test]
fn bindings_match_headers() {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let include_dir = manifest.join("../../../include");
    let checked_in_path = manifest.join("src/bindings.rs");
    assert!(
        include_dir.join("adaptenv/adaptenv.h").is_file(),
        "the repository's include/ folder is not at {}",
        include_dir.display()
    );

    // bindgen panics when it cannot load libclang; tell that apart from a
    // real failure.
    let builder = adaptenv_bindgen_builder(&manifest.join("wrapper.h"), &include_dir);
    let generated = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || builder.generate())) {
        Ok(Ok(bindings)) => bindings.to_string(),
        Ok(Err(e)) => panic!("bindgen failed on the public headers: {e}"),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            if msg.contains("libclang") && !flag("ADAPTENV_REQUIRE_BINDGEN") {
                eprintln!(
                    "SKIPPED bindings_match_headers: libclang is not available ({msg}); \
                     install libclang-dev (scripts/install-deps.sh) to run this check"
                );
                return;
            }
            std::panic::resume_unwind(payload);
        }
    };

    if flag("ADAPTENV_BLESS") {
        std::fs::write(&checked_in_path, &generated).expect("write src/bindings.rs");
        eprintln!("rewrote {}", checked_in_path.display());
        return;
    }
    let checked_in = std::fs::read_to_string(&checked_in_path).expect("read src/bindings.rs");
    if checked_in != generated {
        let first_diff = checked_in
            .lines()
            .zip(generated.lines())
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .map(|(i, (a, b))| format!("line {}:\n  checked in: {a}\n  generated:  {b}", i + 1))
            .unwrap_or_else(|| "one file is a prefix of the other".to_string());
        panic!(
            "src/bindings.rs is out of date with the headers ({first_diff}).\n\
             Regenerate it with: ADAPTENV_BLESS=1 cargo test -p adaptenv-sys --test bindings_up_to_date"
        );
    }
}
