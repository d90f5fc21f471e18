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
  # Issue 15's bars over several seeds (check_seeds.cmake), at what the pipeline reaches now on
  # seeds 5 and 6 (measured, see the rgbd note of issue 15): scale-ICP (view evidence, score
  # search and 6 axis turns) 5/6 top-1, no gross miss (mug_08's handle was turned 42 deg without
  # the axis starts), upper median size error 0.68% (4.7% before the score search: the bar fails
  # there); CPD (view evidence, with the scale-ICP starts it turns on) 6/6, 2 gross misses (the
  # right mugs with the handle turned 16 and 27 deg), 0.55% (with the depth consistency score
  # it was 3/6, 1 gross miss, 5.1%). Over seeds 1-6 it is 15/18 and 14/18. With the duel
  # (--duel 4, the demo's default since issue 15's duel) CPD's mug_08 handle is turned back:
  # scale-ICP 5/6, no gross miss, 0.50%; CPD 6/6, 1 gross miss (mug_02's handle, 16 deg, hidden
  # behind the body: a 30 deg turn changes 4 pixels), 0.45%. Over seeds 1-6: 15/18, 2 gross and
  # 13/18, 1 gross (4 without the duel). With the score search of every model for scale-ICP
  # (the demo's default since, `sicp_score_search`): scale-ICP 6/6 (seed 5's mug_02 found, its
  # handle 9.7 deg off), no gross miss, 0.32%; CPD as before.
  # With the support plane (--support on, the default since issue 15's support) seeds 5 and 6
  # give the same (scale-ICP 5/6, 0, 0.50%; CPD 6/6, 1, 0.45%), measured without the score search
  # of every model.
  add_test(NAME demo_seeds
      COMMAND ${CMAKE_COMMAND} -DDEMO=$<TARGET_FILE:cadfit-demo>
              -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/demo-seeds "-DSEEDS=5;6" "-DMETHODS=sicp;cpd"
              "-DMIN_TOP1=5;6" "-DMAX_GROSS=0;1" "-DMAX_SIZE=0.015;0.015"
              -P ${CMAKE_CURRENT_SOURCE_DIR}/check_seeds.cmake)
  set_tests_properties(demo_seeds PROPERTIES TIMEOUT 900)
  # The three longest tests of the release build (single-threaded demo runs): started first, so
  # that the short tests fill the other core (ctest -j orders by COST when it has no timings).
  set_tests_properties(demo_seeds PROPERTIES COST 180)
  set_tests_properties(rgbd_on_demo_inputs PROPERTIES COST 120)
  set_tests_properties(demo PROPERTIES COST 90)
endif()
