skyprobe_library(storage)
# SHA-256 of each EXR (integrity check and HTTP ETag) comes from OpenSSL's libcrypto.
pkg_check_modules(LIBCRYPTO REQUIRED IMPORTED_TARGET libcrypto)
target_link_libraries(skyprobe_storage PUBLIC skyprobe_hdr skyprobe_products PRIVATE SQLite::SQLite3 PkgConfig::OIIO PkgConfig::LIBCRYPTO)
