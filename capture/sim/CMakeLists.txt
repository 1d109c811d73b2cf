# The physically based simulated sky camera and its ground truth.
skyprobe_library(capture_sim)
target_link_libraries(skyprobe_capture_sim PUBLIC skyprobe_capture PRIVATE PkgConfig::OPENEXR)
