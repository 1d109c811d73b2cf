# Real cameras through libgphoto2 (USB and PTP/IP), and the recovery ladder around them.
skyprobe_library(capture_gphoto2)
target_link_libraries(skyprobe_capture_gphoto2 PUBLIC skyprobe_capture PRIVATE PkgConfig::GPHOTO2 PkgConfig::LIBUSB)
