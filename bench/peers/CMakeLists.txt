# Side-by-side benchmark against peers: a C copy of pbrt-v4's marginal /
# conditional sampler (pwc2d), ae_bench_peers, and mitsuba_peer.py (Mitsuba 3
# from PyPI against the Python package). docs/peers.md says how to run them.

add_library(ae_pwc2d STATIC pwc2d.c)
target_include_directories(ae_pwc2d PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(ae_pwc2d PRIVATE ${AE_WARNINGS})
target_link_libraries(ae_pwc2d PUBLIC m)

add_executable(ae_bench_peers ae_bench_peers.c)
target_link_libraries(ae_bench_peers PRIVATE adaptenv ae_pwc2d ae_testmaps m)
target_compile_options(ae_bench_peers PRIVATE ${AE_WARNINGS})

# ae_reach: which cells a float u can reach, adaptenv beside pwc2d (exact
# counts from the library's internals: lib/ as its include directory).
add_executable(ae_reach ae_reach.c)
target_link_libraries(ae_reach PRIVATE adaptenv_static ae_pwc2d ae_testmaps m)
target_include_directories(ae_reach PRIVATE ${PROJECT_SOURCE_DIR}/lib)
target_compile_options(ae_reach PRIVATE ${AE_WARNINGS})

if(AE_BUILD_TESTS)
  add_executable(test_pwc2d test_pwc2d.c)
  target_link_libraries(test_pwc2d PRIVATE ae_pwc2d ae_testmaps m)
  target_compile_options(test_pwc2d PRIVATE ${AE_WARNINGS})
  add_test(NAME pwc2d COMMAND test_pwc2d)
endif()
