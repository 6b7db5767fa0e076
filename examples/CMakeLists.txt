# Examples: programs that use only the installed public API.

# ae_sample_map: procedural (or EXR) map -> sampler -> PNG with the samples drawn over it.
add_executable(ae_sample_map sample_map.c)
target_link_libraries(ae_sample_map PRIVATE adaptenv ae_testmaps m)
target_compile_options(ae_sample_map PRIVATE ${AE_WARNINGS})
if(TARGET adaptenv_exr)
  target_link_libraries(ae_sample_map PRIVATE adaptenv_exr)
  target_compile_definitions(ae_sample_map PRIVATE AE_SAMPLE_MAP_WITH_EXR)
endif()
