# Header self-containment test, run by ctest as `cmake -P`.
#
# Every public header include/adaptenv/*.h and opencl/*.h (minus EXCLUDE) is included ALONE,
# first, in its own translation unit, and compiled
#   as C99:    -std=c99 -pedantic -Wall -Wextra -Werror
#   as C++11:  -std=c++11 -Wall -Wextra -Werror
# (-fsyntax-only: nothing is linked). New headers are picked up automatically;
# a header that needs an optional dependency goes in EXCLUDE when it is off.
#
# Inputs (-D): SOURCE_DIR, WORK_DIR, C_COMPILER, CXX_COMPILER, EXCLUDE ("|"-separated list of
# file names, e.g. exr.h).
foreach(v SOURCE_DIR WORK_DIR C_COMPILER CXX_COMPILER)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "check_headers.cmake: -D${v}=... missing")
  endif()
endforeach()

string(REPLACE "|" ";" EXCLUDE "${EXCLUDE}")

# adaptenv/opencl/: the device headers, written for C, C++ and OpenCL C alike
# (no OpenCL needed to compile them as C).
file(GLOB headers RELATIVE "${SOURCE_DIR}/include/adaptenv" "${SOURCE_DIR}/include/adaptenv/*.h"
  "${SOURCE_DIR}/include/adaptenv/opencl/*.h")
list(SORT headers)
if(DEFINED EXCLUDE AND EXCLUDE)
  list(REMOVE_ITEM headers ${EXCLUDE})
endif()
list(LENGTH headers n)
if(n EQUAL 0)
  message(FATAL_ERROR "no public headers found under ${SOURCE_DIR}/include/adaptenv")
endif()

file(REMOVE_RECURSE "${WORK_DIR}")
file(MAKE_DIRECTORY "${WORK_DIR}")

set(failures 0)
foreach(h ${headers})
  string(MAKE_C_IDENTIFIER "${h}" id)
  # The typedef keeps a header of macros only (export.h) from leaving an empty
  # translation unit, which ISO C forbids (-pedantic).
  set(body "#include <adaptenv/${h}>\ntypedef int ae_header_test_${id};\n")
  file(WRITE "${WORK_DIR}/${id}.c" "${body}")
  file(WRITE "${WORK_DIR}/${id}.cpp" "${body}")
  foreach(lang C CXX)
    if(lang STREQUAL "C")
      set(cmd "${C_COMPILER}" -std=c99 -pedantic -Wall -Wextra -Werror "${WORK_DIR}/${id}.c")
    else()
      set(cmd "${CXX_COMPILER}" -std=c++11 -Wall -Wextra -Werror "${WORK_DIR}/${id}.cpp")
    endif()
    execute_process(COMMAND ${cmd} -fsyntax-only "-I${SOURCE_DIR}/include"
      RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
    if(rc EQUAL 0)
      message(STATUS "ok    ${lang}  adaptenv/${h}")
    else()
      message(STATUS "FAIL  ${lang}  adaptenv/${h}\n${out}")
      math(EXPR failures "${failures} + 1")
    endif()
  endforeach()
endforeach()

if(failures GREATER 0)
  message(FATAL_ERROR "${failures} header compilation(s) failed")
endif()
message(STATUS "${n} headers compile standalone as C99 and C++11")
