find_package(Threads REQUIRED)

set(AE_CORE_SOURCES
  common/status.c
  common/version.c
  common/config_struct.c
  common/parallel.c
  common/memory.c
  common/cpu_features.c
  tables/quantize.c
  map/envmap.c
  tables/tile_table.c tables/tile_table_wide.c
  sampler/sampler.c
  batch/batch.c
  grid/light_grid.c grid/light_grid_learn.c grid/light_grid_commit.c grid/light_grid_query.c
  grid/light_grid_blob.c grid/light_grid_mis.c
)

# SIMD kernels of the batch queries and the SAT build: one file per ISA,
# compiled with that ISA's flags into the same baseline binary; a sampler
# picks one set at create time (common/cpu_features.c knows what runs).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  list(APPEND AE_CORE_SOURCES
    batch/batch_avx2.c batch/batch_avx512.c tables/sat_avx2.c tables/sat_avx512.c)
  set_source_files_properties(batch/batch_avx2.c tables/sat_avx2.c PROPERTIES
    COMPILE_OPTIONS "-mavx2;-mfma")
  set_source_files_properties(batch/batch_avx512.c tables/sat_avx512.c PROPERTIES COMPILE_OPTIONS
    "-mavx512f;-mavx512dq;-mavx512bw;-mavx512vl;-mavx2;-mfma")
endif()

# One set of objects, compiled once, serves the shared and the static library.
add_library(adaptenv_objects OBJECT ${AE_CORE_SOURCES})
target_include_directories(adaptenv_objects PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>)
# Internal headers are named from lib/ ("common/memory.h"); lib/ is the only
# private include directory.
target_include_directories(adaptenv_objects PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(adaptenv_objects PRIVATE AE_BUILDING_LIBRARY _POSIX_C_SOURCE=200809L)
# The importance weights and quantization must be bit-identical on every
# backend: no contracted multiply-adds.
target_compile_options(adaptenv_objects PRIVATE ${AE_WARNINGS} -ffp-contract=off)
set_target_properties(adaptenv_objects PROPERTIES
  C_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON POSITION_INDEPENDENT_CODE ON)

add_library(adaptenv SHARED $<TARGET_OBJECTS:adaptenv_objects>)
add_library(adaptenv_static STATIC $<TARGET_OBJECTS:adaptenv_objects>)
foreach(t adaptenv adaptenv_static)
  target_include_directories(${t} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${t} PRIVATE Threads::Threads m)
endforeach()
target_link_libraries(adaptenv_static INTERFACE Threads::Threads m)
target_compile_definitions(adaptenv_static PUBLIC AE_STATIC_DEFINE)
set_target_properties(adaptenv PROPERTIES
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR} EXPORT_NAME adaptenv)
set_target_properties(adaptenv_static PROPERTIES OUTPUT_NAME adaptenv EXPORT_NAME adaptenv_static)
add_library(adaptenv::adaptenv ALIAS adaptenv)
add_library(adaptenv::adaptenv_static ALIAS adaptenv_static)

set(AE_INSTALL_TARGETS adaptenv adaptenv_static)

if(AE_WITH_OPENEXR)
  # What this OpenEXRCore cannot decode (DWAA/DWAB before 3.1.10) is decoded
  # with OpenEXR's C++ library (exr/envmap_exr_cxx.cpp). Its own object target
  # gives it the C++ warnings and hidden visibility; the objects go into
  # adaptenv_exr, which links OpenEXR privately (the core never does).
  add_library(adaptenv_exr_cxx OBJECT exr/envmap_exr_cxx.cpp)
  target_include_directories(adaptenv_exr_cxx PRIVATE ${PROJECT_SOURCE_DIR}/include
    ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(adaptenv_exr_cxx PRIVATE AE_BUILDING_LIBRARY)
  target_compile_options(adaptenv_exr_cxx PRIVATE ${AE_CXX_WARNINGS})
  target_link_libraries(adaptenv_exr_cxx PRIVATE OpenEXR::OpenEXR)
  set_target_properties(adaptenv_exr_cxx PROPERTIES
    CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON POSITION_INDEPENDENT_CODE ON)

  add_library(adaptenv_exr SHARED exr/envmap_exr.c $<TARGET_OBJECTS:adaptenv_exr_cxx>)
  target_include_directories(adaptenv_exr PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_include_directories(adaptenv_exr PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(adaptenv_exr PRIVATE AE_BUILDING_LIBRARY)
  target_compile_options(adaptenv_exr PRIVATE ${AE_WARNINGS})
  target_link_libraries(adaptenv_exr PUBLIC adaptenv PRIVATE OpenEXR::OpenEXRCore OpenEXR::OpenEXR)
  set_target_properties(adaptenv_exr PROPERTIES
    C_VISIBILITY_PRESET hidden LINKER_LANGUAGE CXX
    VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
    EXPORT_NAME adaptenv_exr)
  add_library(adaptenv::adaptenv_exr ALIAS adaptenv_exr)
  list(APPEND AE_INSTALL_TARGETS adaptenv_exr)
endif()

# GNU-style linkers: export exactly the ae_ API (see exports.map).
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  foreach(t adaptenv adaptenv_exr)
    if(TARGET ${t})
      target_link_options(${t} PRIVATE "LINKER:--version-script=${CMAKE_CURRENT_SOURCE_DIR}/exports.map")
      set_property(TARGET ${t} APPEND PROPERTY LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
    endif()
  endforeach()
endif()


# ---- OpenCL: optional adaptenv_opencl; the core never links OpenCL.
find_package(OpenCL QUIET)
option(AE_WITH_OPENCL "Build adaptenv_opencl (OpenCL device code and host library)" ${OpenCL_FOUND})
if(AE_WITH_OPENCL AND NOT OpenCL_FOUND)
  message(WARNING "AE_WITH_OPENCL: OpenCL not found (ocl-icd-opencl-dev, opencl-headers); switched off")
  set(AE_WITH_OPENCL OFF CACHE BOOL "Build adaptenv_opencl" FORCE)
endif()
if(AE_WITH_OPENCL)
  set(_ae_cl_src ${CMAKE_CURRENT_BINARY_DIR}/ae_cl_source.c)
  # The device source, in order: the installed device headers, then adaptenv.cl.
  set(_ae_cl_headers ${PROJECT_SOURCE_DIR}/include/adaptenv/opencl/layout.h
    ${PROJECT_SOURCE_DIR}/include/adaptenv/opencl/shared_math.h)
  set(_ae_cl_device ${_ae_cl_headers} ${PROJECT_SOURCE_DIR}/opencl/adaptenv.cl)
  string(REPLACE ";" "|" _ae_cl_device_arg "${_ae_cl_device}")
  add_custom_command(OUTPUT ${_ae_cl_src}
    COMMAND ${CMAKE_COMMAND} -DOUT=${_ae_cl_src} "-DDEVICE=${_ae_cl_device_arg}"
      -DKERNELS=${PROJECT_SOURCE_DIR}/opencl/adaptenv_kernels.cl
      -P ${PROJECT_SOURCE_DIR}/opencl/embed.cmake
    DEPENDS ${_ae_cl_device} ${PROJECT_SOURCE_DIR}/opencl/adaptenv_kernels.cl
      ${PROJECT_SOURCE_DIR}/opencl/embed.cmake
    COMMENT "Embedding the OpenCL device code" VERBATIM)
  add_library(adaptenv_opencl SHARED opencl/opencl.c opencl/opencl_buffers.c
    opencl/opencl_tables.c opencl/opencl_queries.c opencl/opencl_grid.c
    opencl/opencl_grid_commit.c opencl/opencl_grid_reports.c ${_ae_cl_src})
  target_include_directories(adaptenv_opencl PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_include_directories(adaptenv_opencl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(adaptenv_opencl PRIVATE AE_BUILDING_LIBRARY _POSIX_C_SOURCE=200809L
    PUBLIC CL_TARGET_OPENCL_VERSION=300)
  target_compile_options(adaptenv_opencl PRIVATE ${AE_WARNINGS} -ffp-contract=off)
  target_link_libraries(adaptenv_opencl PUBLIC adaptenv PRIVATE OpenCL::OpenCL m)
  set_target_properties(adaptenv_opencl PROPERTIES
    C_VISIBILITY_PRESET hidden VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
    EXPORT_NAME adaptenv_opencl)
  add_library(adaptenv::adaptenv_opencl ALIAS adaptenv_opencl)
  install(TARGETS adaptenv_opencl EXPORT adaptenvTargets
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(FILES ${PROJECT_SOURCE_DIR}/include/adaptenv/opencl.h
    DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/adaptenv)
  # The device headers, for renderers' kernels (and host code that reads the
  # buffer layouts): <adaptenv/opencl/layout.h>, <adaptenv/opencl/shared_math.h>.
  install(FILES ${_ae_cl_headers} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/adaptenv/opencl)
  # The device code for renderers that #include it: -I<prefix>/include -I<prefix>/share/adaptenv/opencl
  install(FILES ${PROJECT_SOURCE_DIR}/opencl/adaptenv.cl
    DESTINATION ${CMAKE_INSTALL_DATADIR}/adaptenv/opencl)
endif()

# ---- install and export -------------------------------------------------
include(CMakePackageConfigHelpers)
set(AE_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/adaptenv)
install(TARGETS ${AE_INSTALL_TARGETS} EXPORT adaptenvTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(AE_INSTALL_HEADERS adaptenv.h export.h version.h status.h envmap.h sampler.h light_grid.h batch.h)
if(AE_WITH_OPENEXR)
  list(APPEND AE_INSTALL_HEADERS exr.h)
endif()
list(TRANSFORM AE_INSTALL_HEADERS PREPEND ${PROJECT_SOURCE_DIR}/include/adaptenv/)
install(FILES ${AE_INSTALL_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/adaptenv)
install(EXPORT adaptenvTargets NAMESPACE adaptenv:: DESTINATION ${AE_CMAKE_DIR})
set(AE_CONFIG_WITH_OPENEXR ${AE_WITH_OPENEXR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/adaptenvConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/adaptenvConfig.cmake INSTALL_DESTINATION ${AE_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/adaptenvConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/adaptenvConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/adaptenvConfigVersion.cmake DESTINATION ${AE_CMAKE_DIR})
# adaptenv.pc finds its prefix from its own place (${pcfiledir}), so that
# `cmake --install BUILD --prefix DIR` gives a working file for any DIR.
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}" OR IS_ABSOLUTE "${CMAKE_INSTALL_INCLUDEDIR}")
  set(AE_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
  set(AE_PC_LIBDIR "${CMAKE_INSTALL_FULL_LIBDIR}")
  set(AE_PC_INCLUDEDIR "${CMAKE_INSTALL_FULL_INCLUDEDIR}")
else()
  file(RELATIVE_PATH _ae_pc_up "/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/")
  string(REGEX REPLACE "/$" "" _ae_pc_up "${_ae_pc_up}")
  set(AE_PC_PREFIX "\${pcfiledir}/${_ae_pc_up}")
  set(AE_PC_LIBDIR "\${prefix}/${CMAKE_INSTALL_LIBDIR}")
  set(AE_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
endif()
configure_file(${PROJECT_SOURCE_DIR}/cmake/adaptenv.pc.in ${CMAKE_CURRENT_BINARY_DIR}/adaptenv.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/adaptenv.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
