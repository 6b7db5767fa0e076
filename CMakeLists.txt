cmake_minimum_required(VERSION 3.16)

file(STRINGS include/adaptenv/version.h _ae_version_line REGEX "define AE_VERSION_STRING")
string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+" AE_VERSION_FROM_HEADER "${_ae_version_line}")
project(adaptenv VERSION ${AE_VERSION_FROM_HEADER} LANGUAGES C CXX)

option(AE_BUILD_TESTS "Build the tests" ON)
option(AE_BUILD_BENCH "Build the benchmarks" ON)
option(AE_BUILD_EXAMPLES "Build the examples" ON)
option(AE_WITH_OPENEXR "Build adaptenv_exr (EXR loading through OpenEXR)" ON)
option(AE_SANITIZE "Build everything with ASan+UBSan" OFF)
option(AE_TSAN "Build everything with ThreadSanitizer" OFF)
option(AE_WERROR "Treat warnings as errors on our own targets" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 11)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

include(GNUInstallDirs)

if(AE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(AE_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

# Warnings for our own targets only.
set(AE_WARNINGS -Wall -Wextra -Wshadow -Wstrict-prototypes -Wmissing-prototypes -Wno-unused-parameter)
set(AE_CXX_WARNINGS -Wall -Wextra)
if(AE_WERROR)
  list(APPEND AE_WARNINGS -Werror)
  list(APPEND AE_CXX_WARNINGS -Werror)
endif()

if(AE_WITH_OPENEXR)
  find_package(OpenEXR CONFIG)
  if(NOT OpenEXR_FOUND)
    message(WARNING "OpenEXR not found: adaptenv_exr is not built")
    set(AE_WITH_OPENEXR OFF)
  endif()
endif()

add_subdirectory(lib)

if(AE_BUILD_TESTS OR AE_BUILD_BENCH OR AE_BUILD_EXAMPLES)
  add_subdirectory(tests/support)
endif()

if(AE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(AE_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(AE_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
# Fuzz targets (AE_BUILD_FUZZERS, clang) and their corpus replay tests.
add_subdirectory(fuzz)

# API reference (Doxygen, warnings as errors): cmake --build BUILD --target ae_docs.
# Not part of the default build; needs doxygen and python3 (the header filter).
find_package(Doxygen QUIET)
find_package(Python3 QUIET COMPONENTS Interpreter)
if(DOXYGEN_FOUND AND Python3_Interpreter_FOUND)
  set(AE_DOCS_OUTPUT ${CMAKE_BINARY_DIR}/docs)
  configure_file(docs/Doxyfile.in ${CMAKE_BINARY_DIR}/Doxyfile @ONLY)
  add_custom_target(ae_docs
    COMMAND Doxygen::doxygen ${CMAKE_BINARY_DIR}/Doxyfile
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    COMMENT "Doxygen API reference in ${AE_DOCS_OUTPUT}/html"
    VERBATIM)
endif()
