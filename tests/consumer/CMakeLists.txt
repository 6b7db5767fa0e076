# A tiny project that uses an INSTALLED adaptenv, as a renderer would.
# Run by tests/package/consumer.cmake; also a model for the README.
cmake_minimum_required(VERSION 3.16)
project(adaptenv_consumer LANGUAGES C)

find_package(adaptenv CONFIG REQUIRED)

# The test passes these to make sure it found the package it just installed.
if(DEFINED AE_EXPECTED_VERSION AND NOT adaptenv_VERSION VERSION_EQUAL AE_EXPECTED_VERSION)
  message(FATAL_ERROR "found adaptenv ${adaptenv_VERSION}, expected ${AE_EXPECTED_VERSION}")
endif()
if(DEFINED AE_EXPECTED_PREFIX)
  get_filename_component(_found "${adaptenv_DIR}" REALPATH)
  get_filename_component(_expected "${AE_EXPECTED_PREFIX}" REALPATH)
  string(FIND "${_found}/" "${_expected}/" _at)
  if(NOT _at EQUAL 0)
    message(FATAL_ERROR "found adaptenv in ${adaptenv_DIR}, expected it under ${AE_EXPECTED_PREFIX}")
  endif()
endif()
message(STATUS "adaptenv ${adaptenv_VERSION} from ${adaptenv_DIR}")

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)

add_executable(consumer_shared main.c)
target_link_libraries(consumer_shared PRIVATE adaptenv::adaptenv)

add_executable(consumer_static main.c)
target_link_libraries(consumer_static PRIVATE adaptenv::adaptenv_static)

if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(consumer_shared PRIVATE -Wall -Wextra -Werror)
  target_compile_options(consumer_static PRIVATE -Wall -Wextra -Werror)
endif()
