# Benchmarks: not tests. Each prints `name: value` lines and accepts --json.

find_package(Threads REQUIRED)

# ae_bench_core: SAT build time against the memory-bound floor, memory per
# pixel, and single-thread sample / pdf throughput on sun-and-sky maps.
add_executable(ae_bench_core bench_core.c)
target_link_libraries(ae_bench_core PRIVATE adaptenv ae_testmaps Threads::Threads m)
target_compile_options(ae_bench_core PRIVATE ${AE_WARNINGS})

# ae_bench_light_grid: adaptive light grid against classical (throughput, memory,
# commit time) and the window-box learning-budget sweep that chose the defaults.
add_executable(ae_bench_light_grid bench_light_grid.c)
target_link_libraries(ae_bench_light_grid PRIVATE adaptenv ae_testmaps m)
target_compile_options(ae_bench_light_grid PRIVATE ${AE_WARNINGS})

# ae_sat_precision: the supplement's Table 2 / Figure 2 — float32,
# double, global uint32 and the library's tile-local SAT errors, difference
# images as PNG (stb_image_write, when libstb-dev is installed). docs/precision.md.
add_executable(ae_sat_precision sat_precision.c)
target_link_libraries(ae_sat_precision PRIVATE adaptenv ae_testmaps m)
target_compile_options(ae_sat_precision PRIVATE ${AE_WARNINGS})
find_path(AE_STB_INCLUDE_DIR stb/stb_image_write.h)
if(AE_STB_INCLUDE_DIR)
  target_include_directories(ae_sat_precision SYSTEM PRIVATE ${AE_STB_INCLUDE_DIR})
  target_compile_definitions(ae_sat_precision PRIVATE AE_HAVE_STB_IMAGE_WRITE)
endif()

# ae_bench_simd: batch sample / pdf on every ISA against the scalar path in
# the same run, one thread and all cores, and the SAT build against the floor.
add_executable(ae_bench_simd bench_simd.c)
target_link_libraries(ae_bench_simd PRIVATE adaptenv ae_testmaps Threads::Threads m)
target_compile_options(ae_bench_simd PRIVATE ${AE_WARNINGS})

# time_vs_error: a Python driver (numpy, matplotlib) around
# examples' ae_render; `cmake --build <dir> --target time_vs_error` runs its
# default configuration (outputs in out/time_vs_error). Only where the
# renderer is built (Embree, tinyobjloader, OpenEXR).
find_package(embree 3 QUIET)
find_package(tinyobjloader QUIET)
find_package(Python3 COMPONENTS Interpreter QUIET)
if(AE_BUILD_EXAMPLES AND embree_FOUND AND tinyobjloader_FOUND AND AE_WITH_OPENEXR AND Python3_FOUND
   AND EXISTS /usr/include/stb/stb_image_write.h)
  add_custom_target(time_vs_error
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/time_vs_error/time_vs_error.py
            --build ${PROJECT_BINARY_DIR} --out ${PROJECT_SOURCE_DIR}/out/time_vs_error
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} USES_TERMINAL)
  add_dependencies(time_vs_error ae_render)
endif()

# ae_bench_opencl: the OpenCL batch kernels and device SAT build
# against the CPU SIMD batch path in the same run; prints the device name.
if(TARGET adaptenv_opencl)
  find_package(OpenCL REQUIRED)
  add_executable(ae_bench_opencl bench_opencl.c)
  target_link_libraries(ae_bench_opencl PRIVATE adaptenv_opencl adaptenv ae_testmaps OpenCL::OpenCL
    Threads::Threads m)
  target_compile_options(ae_bench_opencl PRIVATE ${AE_WARNINGS})
endif()

# bench/peers: adaptenv beside pbrt-v4's sampler (C baseline) and Mitsuba 3.
add_subdirectory(peers)
