skyprobe_library(hdr)
target_link_libraries(skyprobe_hdr PUBLIC skyprobe_capture_strategies skyprobe_capture skyprobe_base PRIVATE PkgConfig::OPENEXR)
# The scalar and AVX2 merge kernels must round identically: no contraction into FMA.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/merge.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/merge_kernels.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/merge_sun_region.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_compile_definitions(skyprobe_hdr PRIVATE SKYPROBE_VERSION_STRING="${PROJECT_VERSION}")
