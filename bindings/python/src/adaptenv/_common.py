"""Shared machinery of the wrappers: the compiled module, status checks,
handle ownership, conversions between C structs and Python/numpy."""
from __future__ import annotations

import dataclasses
import enum
import math
import operator
import re
from typing import Any, Callable, Dict, NamedTuple, Optional, Sequence, Tuple, Type

import numpy as np

from ._adaptenv_cffi import ffi, lib  # type: ignore[import-not-found]

__all__ = ["ffi", "lib"]

# --------------------------------------------------------------------------
# Status codes and exceptions

#: All status codes of the library, generated from the C enum ae_status.
Status = enum.IntEnum(  # type: ignore[misc]
    "Status", {re.sub(r"^AE_(ERROR_)?", "", name): value
               for value, name in sorted(ffi.typeof("ae_status").elements.items())})
Status.__doc__ = ("Status codes of the C library (ae_status) without the AE_ / AE_ERROR_ "
                  "prefix: Status.SUCCESS, Status.INVALID_ARGUMENT, Status.IO, ...")
Status.__module__ = "adaptenv"


class AdaptenvError(Exception):
    """A call into the C library failed.

    Attributes:
        status: the :class:`Status` code the C call returned.
        message: the library's message (``ae_last_error_message()``), or one of
            the binding's own for arguments refused before reaching C.
        index: for vectorised calls, the flat index of the element that failed
            (None otherwise).
    """

    status: int
    message: str
    index: Optional[int]

    def __init__(self, status: int, message: str, index: Optional[int] = None) -> None:
        super().__init__(status, message)
        try:
            self.status = Status(status)
        except ValueError:
            self.status = int(status)
        self.message = message
        self.index = index

    @property
    def status_name(self) -> str:
        """The C name of the status, e.g. ``"AE_ERROR_IO"``."""
        return ffi.string(lib.ae_status_string(int(self.status))).decode("ascii", "replace")

    def __str__(self) -> str:
        where = f" (element {self.index})" if self.index is not None else ""
        return f"{self.status_name}: {self.message}{where}"

    def __reduce__(self):  # picklable despite the custom __init__
        return (self.__class__, (int(self.status), self.message, self.index))


class InvalidArgumentError(AdaptenvError, ValueError):
    """AE_ERROR_INVALID_ARGUMENT: bad pointer, enum, size, stride or shape."""


class OutOfRangeError(AdaptenvError, ValueError):
    """AE_ERROR_OUT_OF_RANGE: u outside [0, 1] or NaN, index outside the map/grid."""


class TooLargeError(AdaptenvError, ValueError):
    """AE_ERROR_TOO_LARGE: sizes beyond the library's limits."""


class OutOfMemoryError(AdaptenvError, MemoryError):
    """AE_ERROR_OUT_OF_MEMORY."""


class InvalidPixelError(AdaptenvError, ValueError):
    """AE_ERROR_INVALID_PIXEL: NaN or infinite pixel (nonfinite=NonfinitePolicy.ERROR)."""


class ZeroEnergyError(AdaptenvError, ValueError):
    """AE_ERROR_ZERO_ENERGY: no pixel (tile, rectangle) with positive importance."""


class FileIOError(AdaptenvError, OSError):
    """AE_ERROR_IO: file missing or unreadable."""

    def __init__(self, status: int, message: str, index: Optional[int] = None) -> None:
        AdaptenvError.__init__(self, status, message, index)
        self.errno = None  # not an OS errno: the status code is in .status
        self.strerror = message


class CorruptDataError(AdaptenvError, ValueError):
    """AE_ERROR_CORRUPT_DATA: broken or truncated file or blob."""


class UnsupportedError(AdaptenvError, NotImplementedError):
    """AE_ERROR_UNSUPPORTED: valid input this build cannot handle."""


class MismatchError(AdaptenvError, ValueError):
    """AE_ERROR_MISMATCH: data made for another map, grid or version."""


class ClosedError(ValueError):
    """The object was closed (``close()`` or the end of its ``with`` block)."""


_ERROR_CLASSES: Dict[int, Type[AdaptenvError]] = {}
for _name, _cls in (("AE_ERROR_INVALID_ARGUMENT", InvalidArgumentError),
                    ("AE_ERROR_OUT_OF_RANGE", OutOfRangeError),
                    ("AE_ERROR_TOO_LARGE", TooLargeError),
                    ("AE_ERROR_OUT_OF_MEMORY", OutOfMemoryError),
                    ("AE_ERROR_INVALID_PIXEL", InvalidPixelError),
                    ("AE_ERROR_ZERO_ENERGY", ZeroEnergyError),
                    ("AE_ERROR_IO", FileIOError),
                    ("AE_ERROR_CORRUPT_DATA", CorruptDataError),
                    ("AE_ERROR_UNSUPPORTED", UnsupportedError),
                    ("AE_ERROR_MISMATCH", MismatchError)):
    if hasattr(lib, _name):
        _ERROR_CLASSES[getattr(lib, _name)] = _cls


def error_class(status: int) -> Type[AdaptenvError]:
    """The exception class raised for `status` (AdaptenvError for unknown codes)."""
    return _ERROR_CLASSES.get(int(status), AdaptenvError)


def last_error_message() -> str:
    """``ae_last_error_message()`` of the calling thread."""
    return ffi.string(lib.ae_last_error_message()).decode("utf-8", "replace")


def report_error(status: int, message: str) -> int:
    """``ae_report_error``: records `message` as this thread's
    ``ae_last_error_message()`` (for code layered on the library, e.g. a
    Python visibility callback reporting its own failure the library's way)
    and returns `status`."""
    msg = ffi.new("char[]", str(message).encode("utf-8"))
    return int(lib.ae_report_error(int(status), b"%s", msg))


def make_error(status: int, index: Optional[int] = None) -> AdaptenvError:
    """The exception for a failed call; reads this thread's message at once."""
    return error_class(status)(status, last_error_message(), index)


def check(status: int) -> None:
    """Raises the matching AdaptenvError subclass unless `status` is success."""
    if status != 0:
        raise make_error(status)


def invalid_argument(message: str) -> InvalidArgumentError:
    """An InvalidArgumentError for arguments refused by the binding itself."""
    return InvalidArgumentError(lib.AE_ERROR_INVALID_ARGUMENT, message)


# --------------------------------------------------------------------------
# Handle ownership

def gc_handle(ptr: Any, release: Callable[[Any], None], *keep_alive: Any) -> Any:
    """Wraps a fresh C handle so that `release` runs when the last reference
    goes. The destructor itself holds `keep_alive` (the parents' handles), so a
    parent is never released before its child, whatever order Python drops
    the objects in (reference counting or the cyclic collector)."""
    def destroy(p: Any, _keep: Tuple[Any, ...] = keep_alive) -> None:
        release(p)
    return ffi.gc(ptr, destroy)


class Owned:
    """Base of the classes that own a C handle.

    ``close()`` (or leaving a ``with`` block) drops this object's reference to
    the handle; the C object is released at once unless a child (a Sampler of
    this EnvMap, a LightGrid of this Sampler) still uses it, and then when the
    last child goes. Every method of a closed object raises ClosedError."""

    _cdata: Any = None

    def _h(self) -> Any:
        h = self._cdata
        if h is None:
            raise ClosedError(f"{type(self).__name__} is closed")
        return h

    @property
    def closed(self) -> bool:
        """True after close()."""
        return self._cdata is None

    def close(self) -> None:
        """Releases this object's hold on the C handle (idempotent)."""
        self._cdata = None

    def __enter__(self):
        self._h()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# --------------------------------------------------------------------------
# Struct conversions

class Rect(NamedTuple):
    """Half-open pixel rectangle [x0, x1) x [y0, y1) (ae_rect)."""
    x0: int
    y0: int
    x1: int
    y1: int


_ENUMS: Dict[str, Type[enum.IntEnum]] = {"ae_status": Status}  # C enum name -> Python enum


def register_enum(cname: str, cls: Type[enum.IntEnum]) -> Type[enum.IntEnum]:
    _ENUMS[cname] = cls
    return cls


def to_python(value: Any, ctype: Any) -> Any:
    """A C value (struct field) as plain Python: structs as dicts (ae_rect as
    Rect), arrays as tuples, enums as their IntEnum where known."""
    kind = ctype.kind
    if kind == "struct":
        d = {name: to_python(getattr(value, name), f.type) for name, f in ctype.fields}
        return Rect(**d) if ctype.cname in ("ae_rect", "struct ae_rect") else d
    if kind == "array":
        return tuple(to_python(value[i], ctype.item) for i in range(ctype.length))
    if kind == "enum":
        cls = _ENUMS.get(ctype.cname.replace("enum ", ""))
        if cls is not None:
            try:
                return cls(value)
            except ValueError:
                return int(value)
        return int(value)
    return value


def struct_dict(ptr: Any) -> Dict[str, Any]:
    """All fields of the struct `ptr` points to (struct_size left out)."""
    ctype = ffi.typeof(ptr).item
    return {name: to_python(getattr(ptr, name), f.type)
            for name, f in ctype.fields if name != "struct_size"}


def sized_struct(ctype: str) -> Any:
    """A zeroed C struct whose struct_size is its size: what the library's
    info calls write into."""
    p = ffi.new(ctype + " *")
    p.struct_size = ffi.sizeof(ctype)
    return p


def c_defaults(ctype: str, init: Callable[[Any], None]) -> Dict[str, Any]:
    """The defaults that the C `*_init` function fills in."""
    p = ffi.new(ctype + " *")
    init(p)
    return struct_dict(p)


def new_config(ctype: str, init: Callable[[Any], None], values: Dict[str, Any]) -> Any:
    """A C config struct filled by `init`, then with `values` set."""
    p = ffi.new(ctype + " *")
    init(p)
    fields = dict(ffi.typeof(p).item.fields)
    for name, v in values.items():
        f = fields[name]
        try:
            if f.type.kind == "array":
                flat = np.asarray(real_array(v, name), dtype=np.float64).reshape(-1)
                if flat.size != f.type.length:
                    raise invalid_argument(f"{name}: expected {f.type.length} values, got {flat.size}")
                setattr(p, name, [float(x) for x in flat])
            elif f.type.kind == "enum":
                setattr(p, name, integer(v, name))
            elif f.type.kind == "primitive" and f.type.cname in ("float", "double"):
                setattr(p, name, real(v, name))
            else:
                setattr(p, name, integer(v, name))
        except (OverflowError, TypeError) as e:
            raise invalid_argument(f"{name}: {e}") from None
    return p


_PY_TYPES = {"float": float, "double": float}


def record_class(ctype: str, name: str, doc: str) -> type:
    """A frozen dataclass with one field per field of the C struct `ctype`
    (generated, so that it follows the header)."""
    fields = []
    for fname, f in ffi.typeof(ctype).fields:
        if fname == "struct_size":
            continue
        t: Any
        if f.type.kind == "struct":
            t = Rect if f.type.cname.endswith("ae_rect") else dict
        elif f.type.kind == "array":
            t = tuple
        elif f.type.kind == "enum":
            t = _ENUMS.get(f.type.cname.replace("enum ", ""), int)
        else:
            t = _PY_TYPES.get(f.type.cname, int)
        fields.append((fname, t))
    cls = dataclasses.make_dataclass(name, fields, frozen=True)
    cls.__doc__ = doc
    cls.__module__ = "adaptenv"
    return cls


def record(cls: type, ptr: Any) -> Any:
    return cls(**struct_dict(ptr))


def _np_format(ctype: Any) -> Any:
    if ctype.kind == "array":
        return (_np_format(ctype.item), ctype.length)
    if ctype.kind == "enum":
        return np.dtype(np.intc)
    names = {"float": np.float32, "double": np.float64, "uint32_t": np.uint32, "int32_t": np.int32,
             "uint64_t": np.uint64, "int64_t": np.int64, "int": np.intc, "size_t": np.uintp,
             "uint16_t": np.uint16, "uint8_t": np.uint8}
    if ctype.kind != "primitive" or ctype.cname not in names:
        raise TypeError(f"no numpy type for C type {ctype.cname}")
    return np.dtype(names[ctype.cname])


def struct_dtype(ctype: str) -> np.dtype:
    """The numpy structured dtype with exactly the layout of the C struct, so
    that arrays of it are passed to C and read back without copies."""
    t = ffi.typeof(ctype)
    names, formats, offsets = [], [], []
    for name, f in t.fields:
        names.append(name)
        formats.append(_np_format(f.type))
        offsets.append(f.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": ffi.sizeof(t)})


# --------------------------------------------------------------------------
# numpy helpers

def float_rows(a: Any, width: int, dtype: Any, what: str) -> np.ndarray:
    """`a` as a C-contiguous array of shape (..., width) of `dtype`; copies
    only when the dtype or the layout requires it."""
    arr = np.ascontiguousarray(real_array(a, what), dtype=dtype)
    _shaped(arr, width, what)
    return arr


def index_array(a: Any, what: str, dtype: Any = np.uint32) -> np.ndarray:
    """Non-negative integer indices as a C-contiguous array of `dtype`."""
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError) as e:
        raise invalid_argument(f"{what}: not an array of integers ({e})") from None
    if arr.dtype.kind not in "iub":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.floor(arr)):
            pass
        else:
            raise invalid_argument(f"{what}: expected integers, got dtype {arr.dtype}")
    if arr.size and (np.min(arr) < 0 or np.max(arr) > np.iinfo(dtype).max):
        raise OutOfRangeError(lib.AE_ERROR_OUT_OF_RANGE,
                              f"{what}: index outside [0, {np.iinfo(dtype).max}]")
    return np.asarray(arr, dtype=dtype, order="C")


def ptr(ctype: str, arr: np.ndarray) -> Any:
    """A C pointer into the (contiguous) numpy array `arr`, without a copy."""
    return ffi.cast(ctype, ffi.from_buffer(arr, require_writable=False))


def rect_ptr(rect: Sequence[int]) -> Any:
    """An ae_rect * from (x0, y0, x1, y1) or a Rect; float coordinates only
    when integral (never truncated)."""
    try:
        vals = list(rect)
    except TypeError:
        raise invalid_argument(f"rect: expected (x0, y0, x1, y1), got {rect!r}") from None
    if len(vals) != 4:
        raise invalid_argument(f"rect: expected (x0, y0, x1, y1), got {rect!r}")
    x0, y0, x1, y1 = (integer(v, "rect") for v in vals)
    p = ffi.new("ae_rect *")
    try:
        p.x0, p.y0, p.x1, p.y1 = x0, y0, x1, y1
    except OverflowError:
        raise OutOfRangeError(lib.AE_ERROR_OUT_OF_RANGE, f"rect {rect!r}: negative or too large") from None
    return p


def integer(v: Any, what: str) -> int:
    """`v` as a Python int: an integer (Python, numpy, 0-d array) or an
    integral finite float; anything else (1.5, NaN, "3", complex) raises
    InvalidArgumentError instead of being truncated or parsed."""
    try:
        return operator.index(v)
    except TypeError:
        pass
    if isinstance(v, (float, np.floating)) or (isinstance(v, np.ndarray) and v.ndim == 0
                                                and v.dtype.kind == "f"):
        f = float(v)
        if math.isfinite(f) and f.is_integer():
            return int(f)
    raise invalid_argument(f"{what}: expected an integer, got {v!r}")


def real(v: Any, what: str) -> float:
    """`v` as a Python float: a real number (not a string, not complex)."""
    if isinstance(v, (str, bytes, complex, np.complexfloating)):
        raise invalid_argument(f"{what}: expected a real number, got {v!r}")
    try:
        return float(v)
    except (TypeError, ValueError):
        raise invalid_argument(f"{what}: expected a real number, got {v!r}") from None


def uint32(v: Any, what: str) -> int:
    """A Python int that fits a uint32_t parameter, or an exception."""
    i = integer(v, what)
    if not 0 <= i <= 0xFFFFFFFF:
        raise OutOfRangeError(lib.AE_ERROR_OUT_OF_RANGE, f"{what} {i}: outside [0, 2^32)")
    return i


# --------------------------------------------------------------------------
# Checks on the caller's arrays, made before any conversion to float32 (so a
# float64 1 + 1e-12 is out of range, not rounded to 1 and accepted).

_F32_MAX = float(np.finfo(np.float32).max)


def real_array(a: Any, what: str) -> np.ndarray:
    """`a` as a numpy array of real numbers, not converted yet: booleans,
    integers and floats as given; object arrays of numbers as float64;
    complex, strings, dates and records raise InvalidArgumentError."""
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError) as e:  # ragged nested sequences
        raise invalid_argument(f"{what}: not an array of numbers ({e})") from None
    kind = arr.dtype.kind
    if kind == "O":
        if any(x is None or isinstance(x, (str, bytes, complex, np.complexfloating))
               for x in arr.flat):  # float() would parse strings, and astype makes None NaN
            raise invalid_argument(f"{what}: expected real numbers, got an object array holding "
                                   "None, strings or complex numbers")
        try:
            return arr.astype(np.float64)
        except (TypeError, ValueError) as e:
            raise invalid_argument(f"{what}: expected real numbers ({e})") from None
    if kind not in "biuf":
        raise invalid_argument(f"{what}: expected real numbers, got dtype {arr.dtype}")
    return arr


def _shaped(arr: np.ndarray, width: int, what: str) -> None:
    if arr.ndim == 0 or arr.shape[-1] != width:
        raise invalid_argument(f"{what}: expected an array of shape (..., {width}), got {arr.shape}")


def _first_bad_row(bad: np.ndarray) -> int:
    """Flat row index of the first True in `bad` (shape (..., width)), the
    element index the C loops report."""
    return int(np.argmax(bad.reshape(-1, bad.shape[-1]).any(axis=1)))


def unit_rows(a: Any, width: int, what: str) -> np.ndarray:
    """Uniforms `a` (shape (..., width)), still in the caller's dtype, whose
    values are checked against [0, 1] (NaN refused) unless they are float32
    (then the C call checks them, reading them in place)."""
    arr = real_array(a, what)
    _shaped(arr, width, what)
    if arr.dtype != np.float32 and arr.size:
        with np.errstate(invalid="ignore"):
            bad = ~((arr >= 0) & (arr <= 1))
        if bad.any():
            i = _first_bad_row(bad)
            v = arr.reshape(-1)[int(np.argmax(bad.reshape(-1)))]
            raise OutOfRangeError(lib.AE_ERROR_OUT_OF_RANGE,
                                  f"{what}: {v!r} outside [0, 1] or NaN", i)
    return arr


def direction_rows(a: Any, what: str) -> np.ndarray:
    """Directions `a` (shape (..., 3)), still in the caller's dtype unless it
    has more range than float32: such rows are checked for zero and
    non-finite values as given, then scaled by a power of two so that the
    conversion to float32 neither overflows nor flushes to zero (an exact
    scaling: the direction, and every answer for it, is unchanged)."""
    arr = real_array(a, what)
    _shaped(arr, 3, what)
    if arr.dtype.kind == "f" and arr.dtype.itemsize > 4 and arr.size:
        with np.errstate(invalid="ignore"):
            m = np.max(np.abs(arr), axis=-1, keepdims=True)
            bad = ~np.isfinite(m) | (m == 0)
        if bad.any():
            raise InvalidArgumentError(lib.AE_ERROR_INVALID_ARGUMENT,
                                       f"{what}: zero or non-finite direction",
                                       _first_bad_row(np.broadcast_to(bad, arr.shape)))
        _, e = np.frexp(m)
        arr = np.ldexp(arr, -e)
    return arr


def point_rows(a: Any, what: str) -> np.ndarray:
    """Points `a` (shape (..., 3)), checked as given to be finite and inside
    float32's range (a position cannot be rescaled)."""
    arr = real_array(a, what)
    _shaped(arr, 3, what)
    if arr.dtype.kind == "f" and arr.dtype.itemsize > 4 and arr.size:
        with np.errstate(invalid="ignore"):
            bad = ~(np.abs(arr) <= _F32_MAX)
        if bad.any():
            raise InvalidArgumentError(lib.AE_ERROR_INVALID_ARGUMENT,
                                       f"{what}: non-finite point or one beyond float32's range",
                                       _first_bad_row(bad))
    return arr
