# Fuzzing. Two uses of the same target sources:
#  - always (with AE_BUILD_TESTS): fuzz_<target>_replay, an ordinary program
#    that feeds every file of fuzz/corpus/<target>/ to LLVMFuzzerTestOneInput;
#    each corpus replays as the ctest test fuzz_<target>_corpus (label fuzz),
#    with any compiler, under ASan/TSan builds too.
#  - AE_BUILD_FUZZERS=ON (clang only): fuzz_<target>, a libFuzzer binary.
#    Configure the whole tree with -DCMAKE_C_FLAGS=-fsanitize=fuzzer-no-link
#    -DAE_SANITIZE=ON so that the library is instrumented too; scripts/fuzz.sh
#    does exactly that and runs each target for a bounded time.
option(AE_BUILD_FUZZERS "Build the libFuzzer targets (requires clang)" OFF)
if(AE_BUILD_FUZZERS AND NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "AE_BUILD_FUZZERS needs clang (CMAKE_C_COMPILER=clang), not ${CMAKE_C_COMPILER_ID}")
endif()

set(AE_FUZZ_TARGETS fuzz_envmap_sat fuzz_sample_pdf)
# The light-grid blob target needs the blob loader.
if(EXISTS ${PROJECT_SOURCE_DIR}/include/adaptenv/light_grid.h)
  file(STRINGS ${PROJECT_SOURCE_DIR}/include/adaptenv/light_grid.h _ae_fuzz_has_load
       REGEX "ae_light_grid_load")
  if(_ae_fuzz_has_load)
    list(APPEND AE_FUZZ_TARGETS fuzz_light_grid_blob)
  endif()
endif()
if(TARGET adaptenv_exr)
  list(APPEND AE_FUZZ_TARGETS fuzz_exr)
endif()

foreach(t ${AE_FUZZ_TARGETS})
  set(_libs adaptenv m)
  if(t STREQUAL "fuzz_exr")
    set(_libs adaptenv_exr adaptenv m)
  endif()
  if(AE_BUILD_FUZZERS)
    add_executable(${t} ${t}.c)
    target_link_libraries(${t} PRIVATE ${_libs})
    target_compile_options(${t} PRIVATE ${AE_WARNINGS} -fsanitize=fuzzer)
    target_link_options(${t} PRIVATE -fsanitize=fuzzer)
    if(t STREQUAL "fuzz_exr")
      # OpenEXR's C++ side: link with the C++ driver (UBSan's C++ runtime).
      set_target_properties(${t} PROPERTIES LINKER_LANGUAGE CXX)
    endif()
  endif()
  if(AE_BUILD_TESTS)
    add_executable(${t}_replay ${t}.c replay_main.c)
    target_link_libraries(${t}_replay PRIVATE ${_libs})
    target_compile_options(${t}_replay PRIVATE ${AE_WARNINGS})
    if(t STREQUAL "fuzz_exr")
      set_target_properties(${t}_replay PROPERTIES LINKER_LANGUAGE CXX)
    endif()
    if(t STREQUAL "fuzz_light_grid_blob")
      target_compile_definitions(${t}_replay PRIVATE AE_FUZZ_HAVE_SEED_WRITER)
    endif()
    add_test(NAME ${t}_corpus COMMAND ${t}_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t})
    set_tests_properties(${t}_corpus PROPERTIES LABELS "fuzz;robustness" TIMEOUT 300)
  endif()
endforeach()

# Regressions: inputs that once broke the library, replayed strictly (the
# replay fails unless the library refuses them with the expected status).
# exr_huge_window.exr: a 569-byte EXR whose header claims a 100000 x 100000
# data window; the loader used to allocate the pixels before checking that
# the file could hold them (now AE_ERROR_CORRUPT_DATA before any allocation).
# exr_required_attr_bad_type.exr, exr_bgy_raw_chunk.exr: found by fuzz_exr:
# half channels B, G, Y (the map keeps Y) in a raw chunk; OpenEXRCore 3.1
# wrote the skipped channels through their null pointers. Skipped channels are
# now decoded into a scratch buffer; the first file also has a 'compression'
# attribute of type 'comyression', which is now AE_ERROR_CORRUPT_DATA.
if(AE_BUILD_TESTS AND TARGET fuzz_exr_replay)
  file(GLOB _ae_exr_regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/*.exr)
  add_test(NAME fuzz_exr_regressions COMMAND fuzz_exr_replay ${_ae_exr_regressions})
  set_tests_properties(fuzz_exr_regressions PROPERTIES
    ENVIRONMENT AE_FUZZ_EXR_STRICT=1 LABELS "fuzz;robustness")
endif()
