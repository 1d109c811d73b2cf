skyprobe_library(hdr)
target_link_libraries(skyprobe_hdr PUBLIC skyprobe_capture PRIVATE PkgConfig::OIIO PkgConfig::OPENEXR)
