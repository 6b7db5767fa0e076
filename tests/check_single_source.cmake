# Fails when a formula of include/adaptenv/opencl/shared_math.h is restated
# in the C core (lib/), the device code (opencl/*.cl) or another header
# (include/): run by ctest as `cmake -DSOURCE_DIR=... -P`.
#
# Checked: (1) no second definition of any shared function, under either of
# its names (ae__NAME in C, ae_cl_NAME on devices); (2) none of the
# polynomial and hash constants written out again (the SIMD and 8-wide
# forms use the header's macros); (3) none of the shared formulas' telltale
# expressions in their scalar form.
if(NOT DEFINED SOURCE_DIR)
  message(FATAL_ERROR "check_single_source.cmake: -DSOURCE_DIR=... missing")
endif()
set(header "${SOURCE_DIR}/include/adaptenv/opencl/shared_math.h")
file(READ "${header}" shared)

file(GLOB_RECURSE files
  "${SOURCE_DIR}/lib/*.c" "${SOURCE_DIR}/lib/*.h" "${SOURCE_DIR}/lib/*.cpp"
  "${SOURCE_DIR}/opencl/*.cl" "${SOURCE_DIR}/include/*.h")
list(REMOVE_ITEM files "${header}")

# (1) the shared functions' names, from their definitions
string(REGEX MATCHALL "AE_SHARED_FN[^\n(]*AE_SHARED\\(([a-z0-9_]+)\\)" defs "${shared}")
set(names "")
foreach(d ${defs})
  string(REGEX REPLACE ".*AE_SHARED\\(([a-z0-9_]+)\\)$" "\\1" n "${d}")
  list(APPEND names ${n})
endforeach()
list(LENGTH names count)
if(count LESS 15)
  message(FATAL_ERROR "found only ${count} shared functions in ${header}: the pattern is stale")
endif()

# (2) constants: the macros' literals, and the hash's multipliers
string(REGEX MATCHALL "#define AE_(SINCOS|SIN|COS|ATAN)_[A-Z0-9_]+ \\(?-?[0-9][0-9.e+-]+" lits "${shared}")
set(constants "")
foreach(l ${lits})
  string(REGEX REPLACE ".* \\(?-?" "" v "${l}")
  if(NOT v STREQUAL "0.66")
    # the mantissa's digits, whatever the sign or exponent written around them
    string(REGEX REPLACE "e[+-][0-9]+$" "" v "${v}")
    list(APPEND constants "${v}")
  endif()
endforeach()
string(REGEX MATCHALL "0x[0-9A-F]+\\)" hexes "${shared}")
foreach(h ${hexes})
  string(REGEX REPLACE "^0x([0-9A-F]+)\\)$" "\\1" h "${h}")
  list(APPEND constants "${h}")
endforeach()
list(LENGTH constants nconst)
if(nconst LESS 30)
  message(FATAL_ERROR "found only ${nconst} shared constants in ${header}: the pattern is stale")
endif()

# (3) scalar forms of the shared formulas
# (no unbalanced square brackets here: they would join list items)
set(formulas
  "atan2\\(sqrt\\("                                   # the lat-long cell map
  "\\) \\* [A-Za-z_>.-]*tile_rows - 1\\)"             # tile index
  "<< 32\\)\\) /"                                     # remap of a uniform
  "\\(double\\)\\((int64_t|long|ae_i64)\\)[a-z_]+(\\[k\\])? \\* ratio\\)" # floor step
  "\\+ big\\) - big"                                  # fixed-point conversion
  "weight \\* \\(double\\)v \\* AE_LG_FIXED_SCALE"            # report units
  "fmax\\(0\\.0, \\(1\\.0 - z\\)"                           # pixel-to-direction
  "\\(c0 == c1\\) \\? 0\\.5"                                # band point
  "inner\\[j\\] <= target"                                  # cell CDF search
  "\\(double\\)[a-z_>.-]*visibility \\* \\(double\\)"            # next-event report estimate
  "AE_LG_MAX_WEIGHT \\? x :"                                 # 32.32 fixed point of a report
  "(world_to_map|R|r)\\[3 \\* i \\+ 1\\] \\* w\\[1\\]"               # map rotation
  "(w2c|world_to_camera)\\[3 \\* i \\+ 1\\] \\* w\\[1\\]"        # camera rotation
  "2\\.0 \\* AE_PI \\* [A-Za-z_>.-]*w /"                      # band solid angle
  "table.[a-z_>.-]*offset \\+ \\((uint64_t|ulong|ae_u64)\\)y \\* [a-z_>.-]*w \\+ \\((uint64_t|ulong|ae_u64)\\)x" # 32-bit SAT entry
)

set(failures "")
foreach(f ${files})
  file(READ "${f}" text)
  file(RELATIVE_PATH rel "${SOURCE_DIR}" "${f}")
  foreach(n ${names})
    # a definition: a line from column 0 that names the function, then '{'
    if(text MATCHES "(^|\n)[A-Za-z_][A-Za-z0-9_ *]*[ *]ae(__|_cl_)${n}\\([^;{]*\\{")
      list(APPEND failures "${rel}: a second definition of ${n} (shared_math.h has it)")
    endif()
  endforeach()
  string(TOUPPER "${text}" upper)
  foreach(c ${constants})
    string(TOUPPER "${c}" cu)
    string(FIND "${upper}" "${cu}" at)
    if(at GREATER -1)
      list(APPEND failures "${rel}: the shared constant ${c} written out again")
    endif()
  endforeach()
  foreach(re ${formulas})
    if(text MATCHES "${re}")
      list(APPEND failures "${rel}: a shared formula restated (matches ${re})")
    endif()
  endforeach()
endforeach()

if(failures)
  list(JOIN failures "\n  " msg)
  message(FATAL_ERROR "restated shared math (use include/adaptenv/opencl/shared_math.h):\n  ${msg}")
endif()
message(STATUS "${count} shared functions and ${nconst} constants, each defined once")
