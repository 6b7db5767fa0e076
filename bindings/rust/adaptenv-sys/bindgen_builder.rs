// The one bindgen configuration that produced src/bindings.rs. Included by
// tests/bindings_up_to_date.rs, which regenerates the file and compares it
// with the checked-in copy (or rewrites it with ADAPTENV_BLESS=1).
//
// `include_dir` is the repository's include/ folder.
fn adaptenv_bindgen_builder(wrapper: &std::path::Path, include_dir: &std::path::Path) -> bindgen::Builder {
    bindgen::Builder::default()
        .header(wrapper.to_str().expect("wrapper path is UTF-8"))
        .clang_arg(format!("-I{}", include_dir.display()))
        .clang_arg("-std=c11")
        // Only the library's own API, not <stdint.h> and friends.
        .allowlist_function("ae_.*")
        .allowlist_type("ae_.*")
        .allowlist_var("AE_.*")
        // C enums become newtypes (`ae_status(pub u32)` with associated
        // constants): a value the Rust side does not know (a newer library)
        // is then a value, not undefined behaviour.
        .default_enum_style(bindgen::EnumVariation::NewType { is_bitfield: false, is_global: false })
        .prepend_enum_name(false)
        .derive_default(false)
        .derive_debug(true)
        .derive_copy(true)
        .layout_tests(true)
        .generate_comments(false)
        .use_core()
        // The crates' own floor (rust-version 1.85, edition 2024: `unsafe extern "C"`).
        .rust_target(bindgen::RustTarget::stable(85, 0).expect("known Rust target"))
        .rust_edition(bindgen::RustEdition::Edition2024)
        .formatter(bindgen::Formatter::Prettyplease)
}
