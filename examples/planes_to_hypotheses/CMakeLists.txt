# cadfit-planes: laser scan -> planes -> furniture hypotheses -> CAD model fits -> hybrid map.
add_executable(cadfit-planes main.cpp)
target_link_libraries(cadfit-planes PRIVATE cadfit_examples_common)
if(PNG_FOUND)
  target_link_libraries(cadfit-planes PRIVATE PNG::PNG)
  target_compile_definitions(cadfit-planes PRIVATE CADFIT_PLANES_PNG=1)
endif()

if(CADFIT_BUILD_TESTS)
  set(runner ${PROJECT_SOURCE_DIR}/examples/tests/run_tool.cmake)
  set(data ${CMAKE_CURRENT_SOURCE_DIR}/testdata)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/planes-test)
  file(MAKE_DIRECTORY ${out})
  # The demo checks itself against the simulated office's ground truth (exit 1 below its bars)
  # and writes its scan and models for the next test.
  add_test(NAME tool_planes_demo COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-planes>;--demo;--json;${out}/demo.json;--map;${out}/demo-map.ply;--write-inputs;${out}/inputs"
    -DEXPECT_RC=0 -P ${runner})
  set_tests_properties(tool_planes_demo PROPERTIES TIMEOUT 600 FIXTURES_SETUP planes_inputs)
  # The same scan and models from files: the JSON names the fitted classes, all accepted.
  add_test(NAME tool_planes_files COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-planes>;${out}/inputs/scan.ply;${out}/inputs/models"
    -DEXPECT_RC=0
    "-DJSON_CHECKS=objects/0/class|shelf|eq;objects/0/accepted|ON|eq;objects/0/position/0|0.55|0.03;objects/1/class|desk|eq;objects/1/accepted|ON|eq;objects/1/model|desk/desk.ply|eq;objects/4/class|conference_table|eq;objects/9/class|chair|eq;objects/9/accepted|ON|eq;planes/0/label|floor|eq"
    -P ${runner})
  set_tests_properties(tool_planes_files PROPERTIES TIMEOUT 600 FIXTURES_REQUIRED planes_inputs)
  # Bad input: one line on stderr, exit code 2.
  add_test(NAME tool_planes_missing_model_dir COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-planes>;${data}/empty.xyz;${data}/no_such_dir"
    -DEXPECT_RC=2 -DEXPECT_STDERR=no_such_dir -P ${runner})
  add_test(NAME tool_planes_bad_model_file COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-planes>;${data}/empty.xyz;${data}/bad_models"
    -DEXPECT_RC=2 -DEXPECT_STDERR=broken.ply -P ${runner})
  add_test(NAME tool_planes_empty_scan COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-planes>;${data}/empty.xyz;${data}/models"
    -DEXPECT_RC=2 -DEXPECT_STDERR=empty.xyz -P ${runner})
  add_test(NAME tool_planes_bad_rules COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-planes>;${data}/empty.xyz;${data}/models;--rules;${data}/bad_rules.txt"
    -DEXPECT_RC=2 "-DEXPECT_STDERR=bad_rules.txt:2:" -P ${runner})
  add_test(NAME tool_planes_bad_up COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:cadfit-planes>;a.ply;b;--up;w" -DEXPECT_RC=2 -DEXPECT_STDERR=--up -P ${runner})
endif()
