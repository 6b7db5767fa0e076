# ae_add_test(NAME name SOURCES a.c ... [LIBS ...] [LABELS ...])
function(ae_add_test)
  cmake_parse_arguments(T "" "NAME" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE adaptenv ae_testmaps m ${T_LIBS})
  target_compile_options(${T_NAME} PRIVATE ${AE_WARNINGS})
  add_test(NAME ${T_NAME} COMMAND ${T_NAME})
  if(T_LABELS)
    set_tests_properties(${T_NAME} PROPERTIES LABELS "${T_LABELS}")
  endif()
endfunction()

# ---- tests (one line each; add yours with a targeted edit) ----

# ---- package tests: public headers, exported symbols, installed package ----
# Lists passed to the scripts use "|" as separator (a ";" would split the argument).
set(_ae_pkg_exclude "")
if(NOT AE_WITH_OPENEXR)
  list(APPEND _ae_pkg_exclude exr.h)
endif()
if(NOT TARGET adaptenv_opencl)
  list(APPEND _ae_pkg_exclude opencl.h)
endif()
string(REPLACE ";" "|" _ae_pkg_exclude "${_ae_pkg_exclude}")
set(_ae_pkg_libs "$<TARGET_FILE:adaptenv>")
if(TARGET adaptenv_exr)
  string(APPEND _ae_pkg_libs "|$<TARGET_FILE:adaptenv_exr>")
endif()
if(TARGET adaptenv_opencl)
  string(APPEND _ae_pkg_libs "|$<TARGET_FILE:adaptenv_opencl>")
endif()
set(_ae_pkg_flags "")
if(AE_SANITIZE)
  set(_ae_pkg_flags "-fsanitize=address,undefined")
elseif(AE_TSAN)
  set(_ae_pkg_flags "-fsanitize=thread")
endif()
find_program(AE_PKG_CONFIG NAMES pkg-config pkgconf)
add_test(NAME package_headers COMMAND ${CMAKE_COMMAND}
  -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/package_headers
  -DC_COMPILER=${CMAKE_C_COMPILER} -DCXX_COMPILER=${CMAKE_CXX_COMPILER}
  "-DEXCLUDE=${_ae_pkg_exclude}" -P ${CMAKE_CURRENT_SOURCE_DIR}/package/check_headers.cmake)
add_test(NAME package_symbols COMMAND ${CMAKE_COMMAND}
  -DNM=${CMAKE_NM} "-DLIBRARIES=${_ae_pkg_libs}" -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
  "-DEXCLUDE=${_ae_pkg_exclude}" -DSANITIZED=$<BOOL:$<OR:$<BOOL:${AE_SANITIZE}>,$<BOOL:${AE_TSAN}>>>
  -P ${CMAKE_CURRENT_SOURCE_DIR}/package/check_symbols.cmake)
add_test(NAME package_consumer COMMAND ${CMAKE_COMMAND}
  -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
  -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/package_consumer
  "-DGENERATOR=${CMAKE_GENERATOR}" "-DMAKE_PROGRAM=${CMAKE_MAKE_PROGRAM}"
  -DC_COMPILER=${CMAKE_C_COMPILER} -DCONFIG=$<CONFIG> -DVERSION=${PROJECT_VERSION}
  "-DEXCLUDE=${_ae_pkg_exclude}" "-DEXTRA_FLAGS=${_ae_pkg_flags}" -DPKG_CONFIG=${AE_PKG_CONFIG} -DREADELF=${CMAKE_READELF}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/package/consumer.cmake)
set_tests_properties(package_headers package_symbols package_consumer PROPERTIES
  LABELS package TIMEOUT 300)

# The math shared by host and device is defined once (shared_math.h): no
# second definition, constant or scalar formula in lib/, opencl/ or include/.
add_test(NAME shared_math_single_source COMMAND ${CMAKE_COMMAND}
  -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_single_source.cmake)
set_tests_properties(shared_math_single_source PROPERTIES LABELS package)

# ---- EXR loading (adaptenv_exr); C++ so that the reference files can be
# written with the OpenEXR C++ library, an encoder independent of the
# OpenEXRCore decoder under test. Scratch files go under the build tree.
if(AE_WITH_OPENEXR)
  add_executable(test_exr test_exr.cpp)
  target_link_libraries(test_exr PRIVATE adaptenv_exr adaptenv OpenEXR::OpenEXR)
  target_compile_options(test_exr PRIVATE ${AE_CXX_WARNINGS})
  target_compile_definitions(test_exr PRIVATE
    AE_TEST_EXR_DIR="${CMAKE_CURRENT_BINARY_DIR}/test_exr_files")
  add_test(NAME test_exr COMMAND test_exr WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(test_exr PROPERTIES LABELS exr)
endif()

# ---- light grid ----
ae_add_test(NAME test_light_grid SOURCES test_light_grid.c)
ae_add_test(NAME test_light_grid_window SOURCES test_light_grid_window.c)
ae_add_test(NAME test_light_grid_threads SOURCES test_light_grid_threads.c LIBS pthread)
ae_add_test(NAME test_light_grid_blob SOURCES test_light_grid_blob.c)
# Reads the grid's internals (search hints): lib/ as its include directory.
target_include_directories(test_light_grid_blob PRIVATE ${PROJECT_SOURCE_DIR}/lib)
ae_add_test(NAME test_light_grid_reports SOURCES test_light_grid_reports.c)
ae_add_test(NAME test_light_grid_split SOURCES test_light_grid_split.c)

# ---- core tests: envmap, SAT, sampler statistics, bad input ----
find_package(Threads REQUIRED)
ae_add_test(NAME test_envmap SOURCES test_envmap.c LABELS core)
ae_add_test(NAME test_pixel_map SOURCES test_pixel_map.c LABELS core)
ae_add_test(NAME test_sat SOURCES test_sat.c LABELS core)
ae_add_test(NAME test_sampler_stats SOURCES test_sampler_stats.c LIBS Threads::Threads LABELS core)
ae_add_test(NAME test_u_reach SOURCES test_u_reach.c LABELS core)
ae_add_test(NAME test_bad_input SOURCES test_bad_input.c LIBS Threads::Threads LABELS core)

# ---- numerical robustness ----
ae_add_test(NAME test_extreme_maps SOURCES test_extreme_maps.c LABELS core robustness)
# 32768x16384 one-channel map (about 4.3 GB peak, ~20 s): builds or fails cleanly.
add_test(NAME test_extreme_maps_huge COMMAND test_extreme_maps --huge)
set_tests_properties(test_extreme_maps_huge PROPERTIES LABELS "slow;robustness" TIMEOUT 600)
# Rotated map, pole pixels narrower than the spacing of float directions.
add_test(NAME test_extreme_maps_rotated_pole COMMAND test_extreme_maps --rotated-pole)
set_tests_properties(test_extreme_maps_rotated_pole PROPERTIES
  LABELS "slow;robustness" TIMEOUT 600)

# ---- batch API and SIMD kernels: the default run, then one run
# per ISA (AE_ISA); an ISA this CPU lacks exits 77, which ctest reports as skipped.
ae_add_test(NAME test_batch SOURCES test_batch.c LIBS Threads::Threads LABELS core batch)
foreach(_ae_isa scalar avx2 avx512)
  add_test(NAME test_batch_${_ae_isa} COMMAND test_batch)
  set_tests_properties(test_batch_${_ae_isa} PROPERTIES ENVIRONMENT "AE_ISA=${_ae_isa}"
    SKIP_RETURN_CODE 77 LABELS "core;batch")
endforeach()
# Many threads learning and sampling at once against a serial run; AE_STRESS_SECONDS
# (default 2) and AE_STRESS_THREADS (default 8) set the load. Meant for TSan/ASan trees too.
ae_add_test(NAME test_stress SOURCES test_stress.c LIBS Threads::Threads LABELS robustness)
set_tests_properties(test_stress PROPERTIES TIMEOUT 900)

# ---- example renderer: analytic plane and occluded scene in every
# sampling mode; only where the renderer is built (Embree, tinyobjloader, OpenEXR).
find_package(embree 3 QUIET)
find_package(tinyobjloader QUIET)
if(AE_BUILD_EXAMPLES AND embree_FOUND AND tinyobjloader_FOUND AND AE_WITH_OPENEXR
   AND EXISTS /usr/include/stb/stb_image_write.h)
  ae_add_test(NAME test_render SOURCES test_render.c LIBS ae_rt ae_sky LABELS render)
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/test_render_files)
  target_compile_definitions(test_render PRIVATE
    AE_TEST_RENDER_DIR="${CMAKE_CURRENT_BINARY_DIR}/test_render_files")
  set_tests_properties(test_render PROPERTIES TIMEOUT 300)
endif()

# ---- light-grid batch queries: the default run, then one per ISA.
ae_add_test(NAME test_batch_grid SOURCES test_batch_grid.c LIBS Threads::Threads LABELS core batch)
foreach(_ae_isa scalar avx2 avx512)
  add_test(NAME test_batch_grid_${_ae_isa} COMMAND test_batch_grid)
  set_tests_properties(test_batch_grid_${_ae_isa} PROPERTIES ENVIRONMENT "AE_ISA=${_ae_isa}"
    SKIP_RETURN_CODE 77 LABELS "core;batch")
endforeach()

# ---- OpenCL: adaptenv_opencl against the core on PoCL (or any
# OpenCL device). Exit 77 = skipped, only when no OpenCL platform exists.
if(TARGET adaptenv_opencl)
  find_package(OpenCL REQUIRED)
  set(AE_POCL_CACHE_DIR ${CMAKE_CURRENT_BINARY_DIR}/pocl_cache)
  file(MAKE_DIRECTORY ${AE_POCL_CACHE_DIR})
  ae_add_test(NAME test_opencl SOURCES test_opencl.c LIBS adaptenv_opencl OpenCL::OpenCL LABELS opencl)
  target_include_directories(test_opencl PRIVATE ${PROJECT_SOURCE_DIR}/lib)
  set_tests_properties(test_opencl PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600
    ENVIRONMENT "POCL_CACHE_DIR=${AE_POCL_CACHE_DIR};LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
  # The same in a GPU's shape on PoCL: 256-wide table-build and commit
  # work-groups (CPU devices get 1), local-atomic histograms, one query a
  # work-item.
  add_test(NAME test_opencl_gpu_shape COMMAND test_opencl)
  set_tests_properties(test_opencl_gpu_shape PROPERTIES LABELS opencl SKIP_RETURN_CODE 77 TIMEOUT 600
    ENVIRONMENT "AE_OPENCL_SAT_WG=256;AE_OPENCL_HIST_ROWS=0;AE_OPENCL_LANES=1;POCL_CACHE_DIR=${AE_POCL_CACHE_DIR};LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
endif()

# ---- 64-bit table entries (ae_sampler_config.table_bits) ----
ae_add_test(NAME test_table64 SOURCES test_table64.c LABELS core robustness)
if(TARGET adaptenv_opencl)
  target_link_libraries(test_table64 PRIVATE adaptenv_opencl OpenCL::OpenCL)
  target_compile_definitions(test_table64 PRIVATE AE_TEST_OPENCL)
endif()
