# cadfit-demo: the RGB-D pipeline on a generated table-top frame, checked against ground truth.
if(NOT PNG_FOUND)
  message(STATUS "cadfit-demo needs libpng; skipped")
  return()
endif()
add_executable(cadfit-demo main.cpp)
target_link_libraries(cadfit-demo PRIVATE cadfit_examples_common PNG::PNG)

if(CADFIT_BUILD_TESTS)
  # The demo checks itself against its ground truth (exit status 1 below its bars).
  add_test(NAME demo COMMAND cadfit-demo --out ${CMAKE_CURRENT_BINARY_DIR}/demo-test-out)
  set_tests_properties(demo PROPERTIES TIMEOUT 600)
  # cadfit-rgbd on the files the demo writes: the right best model for each detection.
  # (cadfit-rgbd is defined in ../detection_to_cloud, with the same libpng condition.)
  add_test(NAME rgbd_on_demo_inputs
      COMMAND ${CMAKE_COMMAND} -DDEMO=$<TARGET_FILE:cadfit-demo> -DRGBD=$<TARGET_FILE:cadfit-rgbd>
              -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/rgbd-test -P ${CMAKE_CURRENT_SOURCE_DIR}/check_rgbd.cmake)
  set_tests_properties(rgbd_on_demo_inputs PROPERTIES TIMEOUT 600)
endif()
