# Exported-symbol test, run by ctest as `cmake -P`.
#
# For every shared library in LIBRARIES, `nm -D --defined-only` must list only
# symbols that start with `ae_` (everything else hidden). And every function
# declared AE_API in a checked public header must be exported by one of them
# (a declaration without a definition would only fail at the user's link).
#
# Inputs (-D): NM, LIBRARIES ("|"-separated list of paths), SOURCE_DIR, EXCLUDE ("|"-separated list of
# header file names not checked, e.g. exr.h when adaptenv_exr is not built),
# SANITIZED (ON: tolerate the sanitizer runtime's own symbols).
foreach(v NM LIBRARIES SOURCE_DIR)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "check_symbols.cmake: -D${v}=... missing")
  endif()
endforeach()

string(REPLACE "|" ";" LIBRARIES "${LIBRARIES}")
string(REPLACE "|" ";" EXCLUDE "${EXCLUDE}")

# Symbols the toolchain itself may put in a shared library's dynamic table.
set(toolchain_re "^(_init|_fini|_edata|_end|__bss_start)$")
set(sanitizer_re "^(__asan|__odr_asan|__ubsan|__sanitizer|__tsan|__lsan)")

set(exported "")
set(bad 0)
foreach(lib ${LIBRARIES})
  execute_process(COMMAND "${NM}" -D --defined-only "${lib}"
    RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${NM} -D --defined-only ${lib} failed (${rc}): ${err}")
  endif()
  string(REPLACE "\n" ";" lines "${out}")
  set(count 0)
  foreach(line ${lines})
    # "0000000000001234 T ae_version" (version-definition lines have no address).
    if(NOT line MATCHES "^[0-9a-fA-F]* *([A-Za-z]) ([^ @]+)")
      continue()
    endif()
    set(type "${CMAKE_MATCH_1}")
    set(name "${CMAKE_MATCH_2}")
    if(type STREQUAL "A" OR name MATCHES "${toolchain_re}")
      continue()
    endif()
    if(SANITIZED AND name MATCHES "${sanitizer_re}")
      continue()
    endif()
    if(NOT name MATCHES "^ae_")
      message(STATUS "FAIL  ${lib}: exports '${name}' (type ${type}), which lacks the ae_ prefix")
      math(EXPR bad "${bad} + 1")
    endif()
    list(APPEND exported "${name}")
    math(EXPR count "${count} + 1")
  endforeach()
  message(STATUS "${lib}: ${count} exported symbols")
endforeach()

# Every AE_API function of the checked headers must be exported.
file(GLOB headers RELATIVE "${SOURCE_DIR}/include/adaptenv" "${SOURCE_DIR}/include/adaptenv/*.h")
if(DEFINED EXCLUDE AND EXCLUDE)
  list(REMOVE_ITEM headers ${EXCLUDE})
endif()
set(declared 0)
foreach(h ${headers})
  file(STRINGS "${SOURCE_DIR}/include/adaptenv/${h}" decls REGEX "^[ \t]*AE_API[ \t].*\\(")
  foreach(d ${decls})
    if(d MATCHES "([A-Za-z_][A-Za-z0-9_]*)[ \t]*\\(")
      set(fn "${CMAKE_MATCH_1}")
      math(EXPR declared "${declared} + 1")
      list(FIND exported "${fn}" at)
      if(at EQUAL -1)
        message(STATUS "FAIL  adaptenv/${h} declares ${fn}, which no library exports")
        math(EXPR bad "${bad} + 1")
      endif()
    endif()
  endforeach()
endforeach()
if(declared EQUAL 0)
  message(FATAL_ERROR "found no AE_API declarations in the public headers")
endif()

if(bad GREATER 0)
  message(FATAL_ERROR "${bad} symbol problem(s)")
endif()
message(STATUS "every exported symbol starts with ae_; all ${declared} AE_API functions are exported")
