# Examples: programs that use only the installed public API.

# stb_image_write (Debian's libstb-dev) writes the examples' PNGs.
find_path(AE_STB_INCLUDE_DIR stb/stb_image_write.h)

# ae_sample_map: procedural (or EXR) map -> sampler -> PNG with the samples drawn over it.
if(AE_STB_INCLUDE_DIR)
  add_executable(ae_sample_map sample_map.c)
  target_include_directories(ae_sample_map PRIVATE ${AE_STB_INCLUDE_DIR})
  target_link_libraries(ae_sample_map PRIVATE adaptenv ae_testmaps m)
  target_compile_options(ae_sample_map PRIVATE ${AE_WARNINGS})
  if(TARGET adaptenv_exr)
    target_link_libraries(ae_sample_map PRIVATE adaptenv_exr)
    target_compile_definitions(ae_sample_map PRIVATE AE_SAMPLE_MAP_WITH_EXR)
  endif()
else()
  message(STATUS "ae_sample_map not built (needs stb_image_write: libstb-dev)")
endif()

# ---- example renderer: Embree 3 + tinyobjloader + OpenEXR + stb; skipped
# with a message when any of them is missing, so the core builds without them.
find_package(embree 3 QUIET)
find_package(tinyobjloader QUIET)
find_package(Threads)
if(embree_FOUND AND tinyobjloader_FOUND AND AE_WITH_OPENEXR AND TARGET adaptenv_exr
   AND AE_STB_INCLUDE_DIR)
  add_library(ae_rt_io STATIC renderer/image_io.cpp)
  target_include_directories(ae_rt_io PRIVATE ${AE_STB_INCLUDE_DIR})
  target_link_libraries(ae_rt_io PUBLIC OpenEXR::OpenEXR)
  target_compile_options(ae_rt_io PRIVATE ${AE_CXX_WARNINGS})
  add_library(ae_sky STATIC sky/sky.c)
  target_compile_options(ae_sky PRIVATE ${AE_WARNINGS})
  target_link_libraries(ae_sky PUBLIC m)
  add_executable(ae_make_sky sky/make_sky.c)
  target_link_libraries(ae_make_sky PRIVATE ae_sky ae_rt_io)
  target_compile_options(ae_make_sky PRIVATE ${AE_WARNINGS})
  add_library(ae_rt STATIC renderer/cli.c renderer/render.c renderer/env_light.c renderer/env_adaptive.c
                           renderer/scenes.c renderer/obj_load.cpp)
  target_link_libraries(ae_rt PUBLIC adaptenv embree tinyobjloader::tinyobjloader Threads::Threads m)
  target_compile_options(ae_rt PRIVATE $<$<COMPILE_LANGUAGE:C>:${AE_WARNINGS}>
                                       $<$<COMPILE_LANGUAGE:CXX>:${AE_CXX_WARNINGS}>)
  add_executable(ae_render renderer/main.c)
  target_link_libraries(ae_render PRIVATE ae_rt ae_sky ae_rt_io adaptenv_exr)
  target_compile_options(ae_render PRIVATE ${AE_WARNINGS})
  set(AE_HAVE_RENDERER ON CACHE INTERNAL "ae_render is built")
else()
  message(STATUS "ae_render not built (needs Embree 3, tinyobjloader, OpenEXR and stb)")
  set(AE_HAVE_RENDERER OFF CACHE INTERNAL "ae_render is built")
endif()

# ---- ae_opencl_shade: a renderer kernel (opencl_shade/shade.cl)
# that embeds adaptenv's device code; shade.cl is copied beside the program.
if(TARGET adaptenv_opencl)
  find_package(OpenCL REQUIRED)
  add_executable(ae_opencl_shade opencl_shade/main.c)
  target_link_libraries(ae_opencl_shade PRIVATE adaptenv_opencl adaptenv ae_testmaps OpenCL::OpenCL m)
  target_compile_options(ae_opencl_shade PRIVATE ${AE_WARNINGS})
  add_custom_command(TARGET ae_opencl_shade POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E copy_if_different
      ${CMAKE_CURRENT_SOURCE_DIR}/opencl_shade/shade.cl $<TARGET_FILE_DIR:ae_opencl_shade>/shade.cl)
  if(AE_BUILD_TESTS)
    file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/pocl_cache)
    add_test(NAME example_opencl_shade COMMAND ae_opencl_shade --points 2048 --samples 32)
    set_tests_properties(example_opencl_shade PROPERTIES LABELS opencl SKIP_RETURN_CODE 77
      ENVIRONMENT "POCL_CACHE_DIR=${CMAKE_CURRENT_BINARY_DIR}/pocl_cache;LSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/tests/lsan.supp")
  endif()
endif()
