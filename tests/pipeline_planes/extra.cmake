# test_office1.cpp reads rgbd/sun_open3d's depth PNG with the opt-in cadfit/image/png.hpp, which
# needs libpng.
find_package(PNG REQUIRED)
target_link_libraries(cadfit_test_${module} PRIVATE PNG::PNG)
