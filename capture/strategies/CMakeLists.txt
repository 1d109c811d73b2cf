# The exposure strategies and the frame analysis they judge each frame by.
skyprobe_library(capture_strategies)
target_link_libraries(skyprobe_capture_strategies PUBLIC skyprobe_capture skyprobe_base)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  set_source_files_properties(src/strategy_analysis.cpp PROPERTIES COMPILE_OPTIONS "-O2")
endif()
