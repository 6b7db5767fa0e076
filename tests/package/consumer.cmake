# Installed-package test, run by ctest as `cmake -P`.
#
#  1. cmake --install BUILD_DIR into a fresh prefix under WORK_DIR;
#  2. configures and builds tests/consumer (find_package(adaptenv CONFIG REQUIRED))
#     against that prefix: consumer_shared (adaptenv::adaptenv) and
#     consumer_static (adaptenv::adaptenv_static), runs both, and checks that
#     the static one does not need libadaptenv.so;
#  3. builds tests/consumer/main.c once more with only
#     `pkg-config --cflags --libs adaptenv` (PKG_CONFIG_PATH into the prefix) and
#     runs it, once linked with an rpath and once found through LD_LIBRARY_PATH.
#
# Inputs (-D): BUILD_DIR, SOURCE_DIR, WORK_DIR, GENERATOR, MAKE_PROGRAM,
# C_COMPILER, CONFIG (build type), VERSION (expected package version),
# EXCLUDE ("|"-separated public headers that this build does not install, e.g.
# exr.h without OpenEXR), EXTRA_FLAGS (compile+link flags for the consumer, e.g.
# the sanitizer flags the library was built with), PKG_CONFIG, READELF (optional).
foreach(v BUILD_DIR SOURCE_DIR WORK_DIR GENERATOR C_COMPILER CONFIG VERSION PKG_CONFIG)
  if(NOT DEFINED ${v} OR "${${v}}" STREQUAL "")
    message(FATAL_ERROR "consumer.cmake: -D${v}=... missing")
  endif()
endforeach()

function(run what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${what} failed (${rc}):\n  ${ARGN}\n${out}")
  endif()
  message(STATUS "ok    ${what}")
  set(run_output "${out}" PARENT_SCOPE)
endfunction()

set(prefix "${WORK_DIR}/prefix")
set(cbuild "${WORK_DIR}/build")
file(REMOVE_RECURSE "${WORK_DIR}")
file(MAKE_DIRECTORY "${WORK_DIR}")

# ---- 1. install -----------------------------------------------------------
run("cmake --install" "${CMAKE_COMMAND}" --install "${BUILD_DIR}" --prefix "${prefix}" --config "${CONFIG}")

file(GLOB_RECURSE config_files "${prefix}/*/adaptenvConfig.cmake")
file(GLOB_RECURSE pc_files "${prefix}/*/pkgconfig/adaptenv.pc")
if(NOT config_files OR NOT pc_files)
  message(FATAL_ERROR "the install lacks adaptenvConfig.cmake or adaptenv.pc:\n${config_files}\n${pc_files}")
endif()
list(GET pc_files 0 pc_file)

# Every public header (minus EXCLUDE) must be installed.
string(REPLACE "|" ";" EXCLUDE "${EXCLUDE}")
file(GLOB src_headers RELATIVE "${SOURCE_DIR}/include/adaptenv" "${SOURCE_DIR}/include/adaptenv/*.h")
if(EXCLUDE)
  list(REMOVE_ITEM src_headers ${EXCLUDE})
endif()
# The device headers (adaptenv/opencl/) come with adaptenv_opencl.
list(FIND EXCLUDE "opencl.h" opencl_excluded) # script mode: no IN_LIST (policy CMP0057)
if(opencl_excluded EQUAL -1)
  file(GLOB dev_headers RELATIVE "${SOURCE_DIR}/include/adaptenv"
    "${SOURCE_DIR}/include/adaptenv/opencl/*.h")
  list(APPEND src_headers ${dev_headers})
endif()
file(GLOB_RECURSE umbrella "${prefix}/*/adaptenv/adaptenv.h")
if(NOT umbrella)
  message(FATAL_ERROR "the install lacks adaptenv/adaptenv.h")
endif()
list(GET umbrella 0 umbrella)
get_filename_component(inst_headers_dir "${umbrella}" DIRECTORY)
foreach(h ${src_headers})
  if(NOT EXISTS "${inst_headers_dir}/${h}")
    message(FATAL_ERROR "include/adaptenv/${h} is not installed (add it to the install rules in lib/CMakeLists.txt)")
  endif()
endforeach()
list(LENGTH src_headers n_headers)
message(STATUS "ok    all ${n_headers} public headers installed")
get_filename_component(pc_dir "${pc_file}" DIRECTORY)

# ---- 2. find_package consumer ------------------------------------------------
set(flags_args "")
if(EXTRA_FLAGS)
  list(APPEND flags_args "-DCMAKE_C_FLAGS=${EXTRA_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${EXTRA_FLAGS}")
endif()
set(make_args "")
if(MAKE_PROGRAM)
  list(APPEND make_args "-DCMAKE_MAKE_PROGRAM=${MAKE_PROGRAM}")
endif()
run("configure consumer (find_package)" "${CMAKE_COMMAND}"
  -S "${SOURCE_DIR}/tests/consumer" -B "${cbuild}" -G "${GENERATOR}" ${make_args}
  "-DCMAKE_BUILD_TYPE=${CONFIG}" "-DCMAKE_C_COMPILER=${C_COMPILER}" ${flags_args}
  "-DCMAKE_PREFIX_PATH=${prefix}" "-DAE_EXPECTED_PREFIX=${prefix}" "-DAE_EXPECTED_VERSION=${VERSION}")
run("build consumer (find_package)" "${CMAKE_COMMAND}" --build "${cbuild}" --config "${CONFIG}")

foreach(exe consumer_shared consumer_static)
  set(exe_path "${cbuild}/${exe}")
  if(NOT EXISTS "${exe_path}")
    set(exe_path "${cbuild}/${CONFIG}/${exe}")  # multi-config generators
  endif()
  if(NOT EXISTS "${exe_path}")
    message(FATAL_ERROR "${exe} was not built under ${cbuild}")
  endif()
  run("run ${exe}" "${exe_path}")
  string(STRIP "${run_output}" run_output)
  message(STATUS "      ${run_output}")
  if(exe STREQUAL "consumer_static" AND READELF)
    execute_process(COMMAND "${READELF}" -d "${exe_path}" OUTPUT_VARIABLE dyn RESULT_VARIABLE rc)
    if(rc EQUAL 0 AND dyn MATCHES "NEEDED[^\n]*libadaptenv")
      message(FATAL_ERROR "consumer_static depends on a shared adaptenv library:\n${dyn}")
    endif()
  endif()
endforeach()

# ---- 3. pkg-config consumer ---------------------------------------------------
set(ENV{PKG_CONFIG_PATH} "${pc_dir}")
unset(ENV{PKG_CONFIG_LIBDIR})
run("pkg-config --modversion" "${PKG_CONFIG}" --modversion adaptenv)
string(STRIP "${run_output}" pc_version)
if(NOT pc_version STREQUAL VERSION)
  message(FATAL_ERROR "pkg-config says version '${pc_version}', expected '${VERSION}'")
endif()
run("pkg-config --cflags --libs" "${PKG_CONFIG}" --cflags --libs adaptenv)
string(STRIP "${run_output}" pc_flags_str)
separate_arguments(pc_flags UNIX_COMMAND "${pc_flags_str}")
run("pkg-config --variable=libdir" "${PKG_CONFIG}" --variable=libdir adaptenv)
string(STRIP "${run_output}" pc_libdir)
get_filename_component(pc_libdir_real "${pc_libdir}" REALPATH)
get_filename_component(prefix_real "${prefix}" REALPATH)
string(FIND "${pc_libdir_real}/" "${prefix_real}/" at)
if(NOT at EQUAL 0)
  message(FATAL_ERROR "adaptenv.pc's libdir '${pc_libdir}' is outside the install prefix '${prefix}'")
endif()
separate_arguments(extra UNIX_COMMAND "${EXTRA_FLAGS}")
set(pc_exe "${WORK_DIR}/consumer_pkgconfig")
run("build consumer (pkg-config: ${pc_flags_str})" "${C_COMPILER}" ${extra}
  "${SOURCE_DIR}/tests/consumer/main.c" ${pc_flags} "-Wl,-rpath,${pc_libdir}" -o "${pc_exe}")
run("run consumer_pkgconfig" "${pc_exe}")
string(STRIP "${run_output}" run_output)
message(STATUS "      ${run_output}")
# The README's other way for a prefix the loader does not search: no rpath, the
# library directory in LD_LIBRARY_PATH at run time.
set(pc_exe_norpath "${WORK_DIR}/consumer_pkgconfig_norpath")
run("build consumer (pkg-config, no rpath)" "${C_COMPILER}" ${extra}
  "${SOURCE_DIR}/tests/consumer/main.c" ${pc_flags} -o "${pc_exe_norpath}")
run("run consumer_pkgconfig_norpath with LD_LIBRARY_PATH"
  "${CMAKE_COMMAND}" -E env "LD_LIBRARY_PATH=${pc_libdir}" "${pc_exe_norpath}")
message(STATUS "the installed package works with find_package (shared and static) and pkg-config")
