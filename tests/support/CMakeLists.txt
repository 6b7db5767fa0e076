# Procedural maps and a PRNG shared by tests, benchmarks and examples (not installed).
add_library(ae_testmaps STATIC testmaps.c)
target_include_directories(ae_testmaps PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(ae_testmaps PRIVATE ${AE_WARNINGS})
target_link_libraries(ae_testmaps PUBLIC m)
