skyprobe_library(storage)
target_link_libraries(skyprobe_storage PUBLIC skyprobe_hdr PRIVATE SQLite::SQLite3 PkgConfig::OIIO)
