"""Build of the adaptenv Python package (cffi, out-of-line API mode).

The extension module adaptenv._adaptenv_cffi is compiled against the C library
in one of two ways:

* Bundled (default): CMake builds the library from this repository's sources
  (the repository root is two levels above this file, or $ADAPTENV_SOURCE_DIR),
  installs it into a private prefix under the build folder, and the shared
  libraries are copied into the package next to the extension (RPATH $ORIGIN).
  $ADAPTENV_BUILD_DIR relocates the CMake tree (default: setuptools' build_temp).
* Installed: with $ADAPTENV_PREFIX set, the headers and libraries of that
  installation (`cmake --install ... --prefix PREFIX`) are used; the extension
  records PREFIX's library folder as its RPATH and nothing is copied.

In both cases the cdef is generated from the headers actually compiled against
(see cdefgen.py). adaptenv_exr (EXR loading) is used when the installation has
it (exr.h and libadaptenv_exr); the package then offers EnvMap.from_exr.
"""
from __future__ import annotations

import glob
import os
import re
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext as _build_ext

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cdefgen  # noqa: E402  (lives beside this file, not part of the package)

EXT_NAME = "adaptenv._adaptenv_cffi"


def _source_root() -> str:
    root = os.environ.get("ADAPTENV_SOURCE_DIR") or os.path.normpath(os.path.join(HERE, "..", ".."))
    return root


def _version() -> str:
    """The package version is the C library's (AE_VERSION_STRING)."""
    candidates = []
    if os.environ.get("ADAPTENV_PREFIX"):
        candidates.append(os.path.join(os.environ["ADAPTENV_PREFIX"], "include"))
    candidates.append(os.path.join(_source_root(), "include"))
    for inc in candidates:
        path = os.path.join(inc, "adaptenv", "version.h")
        if os.path.exists(path):
            with open(path) as f:
                m = re.search(r'#define\s+AE_VERSION_STRING\s+"([^"]+)"', f.read())
            if m:
                return m.group(1)
    return "0.0.0"


def _find_libdir(prefix: str) -> str:
    for sub in ("lib", "lib64") + tuple(
            os.path.relpath(p, prefix) for p in sorted(glob.glob(os.path.join(prefix, "lib", "*-linux-*")))):
        d = os.path.join(prefix, sub)
        if glob.glob(os.path.join(d, "libadaptenv.so*")) or glob.glob(os.path.join(d, "libadaptenv*.dylib")):
            return d
    raise RuntimeError(f"adaptenv: no libadaptenv shared library under {prefix}/lib*")


def _run(cmd, **kw) -> None:
    print("adaptenv build:", " ".join(cmd), flush=True)
    subprocess.check_call(cmd, **kw)


def _bundled_prefix(build_temp: str) -> str:
    """Builds and installs the C library with CMake; returns the prefix."""
    root = _source_root()
    if not os.path.exists(os.path.join(root, "CMakeLists.txt")) or \
            not os.path.isdir(os.path.join(root, "include", "adaptenv")):
        raise RuntimeError(
            f"adaptenv: the C sources are not at {root}; build from a checkout of the "
            "repository (pip install ./bindings/python), set ADAPTENV_SOURCE_DIR to one, "
            "or set ADAPTENV_PREFIX to an installed adaptenv")
    cmake = os.environ.get("CMAKE") or shutil.which("cmake")
    if not cmake:
        raise RuntimeError("adaptenv: cmake is needed to build the bundled C library "
                           "(or set ADAPTENV_PREFIX to an installed adaptenv)")
    build_dir = os.path.abspath(os.environ.get("ADAPTENV_BUILD_DIR") or os.path.join(build_temp, "cmake"))
    prefix = os.path.join(build_dir, "_prefix")
    cfg = [cmake, "-S", root, "-B", build_dir, "-DCMAKE_BUILD_TYPE=Release",
           "-DAE_BUILD_TESTS=OFF", "-DAE_BUILD_BENCH=OFF", "-DAE_BUILD_EXAMPLES=OFF",
           "-DAE_SANITIZE=OFF", "-DAE_TSAN=OFF", "-DCMAKE_INSTALL_LIBDIR=lib",
           "-DCMAKE_INSTALL_RPATH=$ORIGIN"]
    if shutil.which("ninja") and not os.path.exists(os.path.join(build_dir, "CMakeCache.txt")):
        cfg += ["-G", "Ninja"]
    _run(cfg)
    jobs = os.environ.get("ADAPTENV_BUILD_JOBS", "2")
    _run([cmake, "--build", build_dir, "--parallel", jobs])
    if os.path.isdir(prefix):
        shutil.rmtree(prefix)  # a header or library dropped from the build must not linger
    _run([cmake, "--install", build_dir, "--prefix", prefix])
    return prefix


class build_ext(_build_ext):
    """Gets the C library, generates the cdef and C source, then compiles."""

    def run(self) -> None:
        from cffi import FFI

        installed = os.environ.get("ADAPTENV_PREFIX")
        prefix = os.path.abspath(installed) if installed else _bundled_prefix(self.build_temp)
        include_dir = os.path.join(prefix, "include")
        libdir = _find_libdir(prefix)

        headers = ["adaptenv.h"]
        libraries = ["adaptenv"]
        has_exr = os.path.exists(os.path.join(include_dir, "adaptenv", "exr.h")) and \
            bool(glob.glob(os.path.join(libdir, "libadaptenv_exr.*")))
        if has_exr:
            headers.append("exr.h")
            libraries.insert(0, "adaptenv_exr")

        ffi = FFI()
        ffi.cdef(cdefgen.generate(include_dir, headers))
        ffi.set_source(EXT_NAME, cdefgen.translation_unit(headers))
        os.makedirs(self.build_temp, exist_ok=True)
        c_file = os.path.join(self.build_temp, "_adaptenv_cffi.c")
        ffi.emit_c_code(c_file)

        ext = self.extensions[0]
        ext.sources = [c_file]
        ext.include_dirs = [include_dir]
        ext.library_dirs = [libdir]
        ext.libraries = libraries
        if installed:
            rpath = libdir
        else:
            rpath = "$ORIGIN"
        # DT_RPATH (not RUNPATH): also used for the libraries' own dependencies.
        ext.extra_link_args = [f"-Wl,-rpath,{rpath}", "-Wl,--disable-new-dtags"]
        # Always compile and link: pip builds in the source tree's build/, and
        # cffi leaves an unchanged C file untouched, so setuptools would keep
        # the extension of an earlier build against the other library (its
        # RPATH, the bundled copies next to it) when only the mode changed.
        self.force = True
        _build_ext.run(self)

        dest = os.path.dirname(self.get_ext_fullpath(EXT_NAME))
        for stale in glob.glob(os.path.join(dest, "libadaptenv*.so*")):
            os.remove(stale)  # left by an earlier bundled build in the same build folder
        if not installed:
            for name in libraries:
                # Runtime names (SONAME): libNAME.so.MAJOR, copied as real files.
                for path in glob.glob(os.path.join(libdir, f"lib{name}.so.*")):
                    if re.fullmatch(rf"lib{name}\.so\.\d+", os.path.basename(path)):
                        target = os.path.join(dest, os.path.basename(path))
                        if os.path.lexists(target):
                            os.remove(target)
                        shutil.copyfile(os.path.realpath(path), target)
                        print(f"adaptenv build: bundled {os.path.basename(path)}", flush=True)


setup(
    version=_version(),
    ext_modules=[Extension(EXT_NAME, sources=[])],
    cmdclass={"build_ext": build_ext},
)
