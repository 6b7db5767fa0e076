//! Status codes and the error type.

use adaptenv_sys as sys;
use std::ffi::CStr;
use std::fmt;

/// Why a call failed: the C library's `ae_status` (never `AE_SUCCESS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Status {
    /// `AE_ERROR_INVALID_ARGUMENT`: NULL pointer, bad enum, bad struct size or stride,
    /// slices of different lengths.
    InvalidArgument,
    /// `AE_ERROR_OUT_OF_RANGE`: a uniform outside `[0, 1]` or NaN, an index outside the map.
    OutOfRange,
    /// `AE_ERROR_TOO_LARGE`: sizes that overflow or exceed the library's limits.
    TooLarge,
    /// `AE_ERROR_OUT_OF_MEMORY`.
    OutOfMemory,
    /// `AE_ERROR_INVALID_PIXEL`: NaN or infinite pixel under [`NonFinite::Error`](crate::NonFinite::Error).
    InvalidPixel,
    /// `AE_ERROR_ZERO_ENERGY`: no pixel (tile, rectangle) with positive importance.
    ZeroEnergy,
    /// `AE_ERROR_IO`: file missing or unreadable.
    Io,
    /// `AE_ERROR_CORRUPT_DATA`: broken or truncated file or blob.
    CorruptData,
    /// `AE_ERROR_UNSUPPORTED`: valid input this build cannot handle.
    Unsupported,
    /// `AE_ERROR_MISMATCH`: data made for another map, grid or version.
    Mismatch,
    /// A code this crate does not know (a newer library).
    Unknown(u32),
}

impl Status {
    /// The status of a raw code; `None` for `AE_SUCCESS`.
    pub fn from_raw(raw: sys::ae_status) -> Option<Status> {
        Some(match raw {
            sys::ae_status::AE_SUCCESS => return None,
            sys::ae_status::AE_ERROR_INVALID_ARGUMENT => Status::InvalidArgument,
            sys::ae_status::AE_ERROR_OUT_OF_RANGE => Status::OutOfRange,
            sys::ae_status::AE_ERROR_TOO_LARGE => Status::TooLarge,
            sys::ae_status::AE_ERROR_OUT_OF_MEMORY => Status::OutOfMemory,
            sys::ae_status::AE_ERROR_INVALID_PIXEL => Status::InvalidPixel,
            sys::ae_status::AE_ERROR_ZERO_ENERGY => Status::ZeroEnergy,
            sys::ae_status::AE_ERROR_IO => Status::Io,
            sys::ae_status::AE_ERROR_CORRUPT_DATA => Status::CorruptData,
            sys::ae_status::AE_ERROR_UNSUPPORTED => Status::Unsupported,
            sys::ae_status::AE_ERROR_MISMATCH => Status::Mismatch,
            sys::ae_status(other) => Status::Unknown(other),
        })
    }

    /// The raw code.
    pub fn to_raw(self) -> sys::ae_status {
        match self {
            Status::InvalidArgument => sys::ae_status::AE_ERROR_INVALID_ARGUMENT,
            Status::OutOfRange => sys::ae_status::AE_ERROR_OUT_OF_RANGE,
            Status::TooLarge => sys::ae_status::AE_ERROR_TOO_LARGE,
            Status::OutOfMemory => sys::ae_status::AE_ERROR_OUT_OF_MEMORY,
            Status::InvalidPixel => sys::ae_status::AE_ERROR_INVALID_PIXEL,
            Status::ZeroEnergy => sys::ae_status::AE_ERROR_ZERO_ENERGY,
            Status::Io => sys::ae_status::AE_ERROR_IO,
            Status::CorruptData => sys::ae_status::AE_ERROR_CORRUPT_DATA,
            Status::Unsupported => sys::ae_status::AE_ERROR_UNSUPPORTED,
            Status::Mismatch => sys::ae_status::AE_ERROR_MISMATCH,
            Status::Unknown(code) => sys::ae_status(code),
        }
    }

    /// The library's name of the code (`"AE_ERROR_IO"`).
    pub fn name(self) -> &'static str {
        // SAFETY: ae_status_string accepts any value and returns a static,
        // never-NULL, NUL-terminated string.
        let s = unsafe { CStr::from_ptr(sys::ae_status_string(self.to_raw())) };
        s.to_str().unwrap_or("AE_ERROR_UNKNOWN")
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A failed call: its [`Status`] and the library's message
/// (`ae_last_error_message()`, read on the failing thread right after the call).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error {
    status: Status,
    message: String,
}

impl Error {
    /// An error made on the Rust side (checks done before calling the library).
    pub(crate) fn new(status: Status, message: impl Into<String>) -> Error {
        Error { status, message: message.into() }
    }

    /// The failure of a C call that returned `status`, with this thread's last message.
    fn from_last(status: Status) -> Error {
        // SAFETY: ae_last_error_message never returns NULL; the string stays
        // valid until the next failing call on this thread, and we copy it now.
        let message = unsafe { CStr::from_ptr(sys::ae_last_error_message()) }
            .to_string_lossy()
            .into_owned();
        Error { status, message }
    }

    /// The status code.
    pub fn status(&self) -> Status {
        self.status
    }

    /// The readable message (e.g. `"ae_envmap_create: pixel (12, 40) channel 1 is NaN"`).
    pub fn message(&self) -> &str {
        &self.message
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.message.is_empty() {
            write!(f, "{}", self.status)
        } else {
            write!(f, "{}: {}", self.status, self.message)
        }
    }
}

impl std::error::Error for Error {}

/// `ae_report_error`: records `message` as this thread's
/// `ae_last_error_message()` and returns `status`, for code layered on the
/// library that reports its own failures the library's way (e.g. a renderer
/// callback whose error should read like the library's). A message with a NUL
/// byte is cut at the NUL.
pub fn report_error(status: Status, message: &str) -> Status {
    let bytes = message.as_bytes();
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    let msg = std::ffi::CString::new(&bytes[..end]).expect("no NUL before `end`");
    // SAFETY: a "%s" format with one NUL-terminated string argument.
    let raw = unsafe { sys::ae_report_error(status.to_raw(), c"%s".as_ptr(), msg.as_ptr()) };
    Status::from_raw(raw).unwrap_or(status)
}

/// This thread's `ae_last_error_message()` (empty if no call failed yet on
/// this thread); [`Error::message`] already holds it for a failed call.
pub fn last_error_message() -> String {
    // SAFETY: never NULL; copied at once.
    unsafe { CStr::from_ptr(sys::ae_last_error_message()) }.to_string_lossy().into_owned()
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Turns a C status into a `Result`, reading the message on this thread.
pub(crate) fn check(raw: sys::ae_status) -> Result<()> {
    match Status::from_raw(raw) {
        None => Ok(()),
        Some(status) => Err(Error::from_last(status)),
    }
}

/// An `InvalidArgument` error made on the Rust side.
pub(crate) fn invalid(message: impl Into<String>) -> Error {
    Error::new(Status::InvalidArgument, message)
}

/// A slice length as the `uint32_t` count a C call takes.
pub(crate) fn count_u32(len: usize, what: &str) -> Result<u32> {
    u32::try_from(len).map_err(|_| Error::new(Status::TooLarge, format!("{what}: {len} elements exceed u32")))
}
