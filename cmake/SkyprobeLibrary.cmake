# skyprobe_library(NAME): a static library from NAME/src/*.cpp with NAME/include as its public
# header root, held to the project's warnings.
function(skyprobe_library name)
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/*.c)
  add_library(skyprobe_${name} STATIC ${sources} ${CMAKE_CURRENT_SOURCE_DIR}/include)
  set_target_properties(skyprobe_${name} PROPERTIES LINKER_LANGUAGE CXX)
  target_include_directories(skyprobe_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(skyprobe_${name} PRIVATE skyprobe_warnings)
endfunction()
