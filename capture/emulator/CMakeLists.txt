# The PTP/IP camera emulator: a camera on 127.0.0.1 that libgphoto2 drives like a real one, its
# frames rendered by the simulated camera (`skyprobe emulate-camera`, the gphoto2 tests).
skyprobe_library(capture_emulator)
target_link_libraries(skyprobe_capture_emulator PUBLIC skyprobe_capture_sim spdlog::spdlog Threads::Threads)
