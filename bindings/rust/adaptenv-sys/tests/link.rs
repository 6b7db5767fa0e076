//! The library links and matches the headers the bindings were made from.

use adaptenv_sys as sys;
use core::ffi::CStr;

#[test]
fn library_version_matches_headers() {
    let v = unsafe { sys::ae_version() };
    assert_eq!(v, sys::AE_VERSION, "header/library version mismatch");
    let s = unsafe { CStr::from_ptr(sys::ae_version_string()) };
    assert_eq!(s.to_bytes_with_nul(), sys::AE_VERSION_STRING);
}

#[test]
fn status_strings() {
    let s = unsafe { CStr::from_ptr(sys::ae_status_string(sys::ae_status::AE_ERROR_IO)) };
    assert_eq!(s.to_str().unwrap(), "AE_ERROR_IO");
}
