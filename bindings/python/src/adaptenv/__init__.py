"""adaptenv: importance sampling of HDR environment maps with learned
visibility (Python bindings of the C library, through cffi).

Main classes:

* :class:`EnvMap` — a lat-long map from a numpy array (H x W x C float32, any
  row stride) or an OpenEXR file (:meth:`EnvMap.from_exr`).
* :class:`Sampler` — the classical tiled sampler (integer summed-area table);
  ``sample(u)`` / ``pdf(dirs)`` on numpy arrays.
* :class:`LightGrid` — the adaptive light grid: learning rays, reports,
  commit, per-cell sampling and pdf, tile distributions, save/load.

Each class owns its C handle (released by the garbage collector, or at once by
``close()`` / a ``with`` block); a Sampler keeps its EnvMap alive and a
LightGrid its Sampler, so objects may be dropped in any order. Failures raise
:class:`AdaptenvError` subclasses carrying the status and the library's
message. Keyword defaults are read from the C library's ``*_init`` functions.
"""
from __future__ import annotations

from ._common import (AdaptenvError, ClosedError, CorruptDataError, FileIOError,
                      InvalidArgumentError, InvalidPixelError, MismatchError, OutOfMemoryError,
                      OutOfRangeError, Rect, Status, TooLargeError, UnsupportedError,
                      ZeroEnergyError, error_class, ffi, last_error_message, lib, report_error)
from .envmap import ENVMAP_DEFAULTS, EnvMap, EnvMapInfo, Importance, NonfinitePolicy
from .light_grid import (LEARNING_RAY_DTYPE, LIGHT_GRID_DEFAULTS, LIGHT_REPORT_DTYPE,
                         MIS_CELL_MEAN, MIS_GLOBAL_MEAN, REPORT_TILE_UNKNOWN, CellInfo, CellState, LearningEstimator, LightGrid,
                         LightGridInfo, light_reports)
from .sampler import (BATCH_DEFAULTS, HAS_BATCH, SAMPLE_DTYPE, SAMPLER_DEFAULTS, Isa, Sampler,
                      SamplerInfo, TileInfo)

if HAS_BATCH:
    from .sampler import batch_isa, isa_name, isa_supported  # noqa: F401

#: Version of this package (the C library's version it was built from).
__version__: str = "{}.{}.{}".format(lib.AE_VERSION_MAJOR, lib.AE_VERSION_MINOR, lib.AE_VERSION_PATCH)

#: AE_VERSION of the headers the extension was compiled against.
HEADER_VERSION: int = int(lib.AE_VERSION)

#: True when EnvMap.from_exr is available (the library has adaptenv_exr).
HAS_EXR: bool = hasattr(lib, "ae_envmap_load_exr")


def library_version() -> int:
    """``ae_version()`` of the library actually loaded (major*10000 + minor*100 + patch)."""
    return int(lib.ae_version())


def library_version_string() -> str:
    """``ae_version_string()`` of the library actually loaded."""
    return ffi.string(lib.ae_version_string()).decode("ascii")


def defaults() -> dict:
    """The C library's defaults of every option struct, by struct name."""
    d = {"ae_envmap_options": dict(ENVMAP_DEFAULTS), "ae_sampler_config": dict(SAMPLER_DEFAULTS),
         "ae_light_grid_config": dict(LIGHT_GRID_DEFAULTS)}
    if HAS_BATCH:
        d["ae_batch_options"] = dict(BATCH_DEFAULTS)
    return d


__all__ = [
    "EnvMap", "Sampler", "LightGrid",
    "EnvMapInfo", "SamplerInfo", "TileInfo", "LightGridInfo", "CellInfo", "Rect",
    "Importance", "NonfinitePolicy", "LearningEstimator", "CellState", "Isa", "Status",
    "SAMPLE_DTYPE", "LEARNING_RAY_DTYPE", "LIGHT_REPORT_DTYPE", "REPORT_TILE_UNKNOWN", "light_reports",
    "MIS_GLOBAL_MEAN", "MIS_CELL_MEAN",
    "ENVMAP_DEFAULTS", "SAMPLER_DEFAULTS", "LIGHT_GRID_DEFAULTS", "BATCH_DEFAULTS",
    "AdaptenvError", "InvalidArgumentError", "OutOfRangeError", "TooLargeError",
    "OutOfMemoryError", "InvalidPixelError", "ZeroEnergyError", "FileIOError",
    "CorruptDataError", "UnsupportedError", "MismatchError", "ClosedError",
    "error_class", "last_error_message", "report_error", "library_version", "library_version_string",
    "defaults", "HAS_EXR", "HAS_BATCH", "HEADER_VERSION", "__version__",
]
if HAS_BATCH:
    __all__ += ["batch_isa", "isa_name", "isa_supported"]
