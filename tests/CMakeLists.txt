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
