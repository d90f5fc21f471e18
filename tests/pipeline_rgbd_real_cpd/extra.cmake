# test_real_frames_cpd.cpp (via ../pipeline_rgbd_real/real_frames.hpp) includes the opt-in cadfit/image/png.hpp, which needs libpng.
find_package(PNG REQUIRED)
target_link_libraries(cadfit_test_${module} PRIVATE PNG::PNG)
