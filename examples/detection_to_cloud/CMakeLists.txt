# cadfit-rgbd: detections in an RGB-D frame -> best CAD model and pose per detection.
if(NOT PNG_FOUND)
  message(STATUS "cadfit-rgbd needs libpng; skipped")
  return()
endif()
add_executable(cadfit-rgbd main.cpp)
target_link_libraries(cadfit-rgbd PRIVATE cadfit_examples_common PNG::PNG)
