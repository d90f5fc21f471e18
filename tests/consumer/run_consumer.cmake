# Builds a tiny downstream project against cadfit, either through find_package after installing
# cadfit into a temporary prefix (MODE=find_package) or through add_subdirectory. The project's
# main.cpp is the usage example of README.md, extracted here so that README's code always compiles.
cmake_minimum_required(VERSION 3.20)
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR}/project)

file(READ ${SOURCE_DIR}/README.md readme)
string(REGEX MATCH "<!-- usage-begin -->[^`]*```cpp\n(.*)```[^`]*<!-- usage-end -->" _ "${readme}")
if(NOT CMAKE_MATCH_1)
  message(FATAL_ERROR "README.md has no usage example between <!-- usage-begin --> and <!-- usage-end -->")
endif()
file(WRITE ${WORK_DIR}/project/main.cpp "${CMAKE_MATCH_1}")
configure_file(${SOURCE_DIR}/tests/consumer/project/CMakeLists.txt ${WORK_DIR}/project/CMakeLists.txt COPYONLY)

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "command failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
endfunction()

# NANOFLANN_DIR (optional): cadfit's CADFIT_NANOFLANN_INCLUDE_DIR, passed on to both modes.
set(nanoflann_arg "")
if(NANOFLANN_DIR)
  set(nanoflann_arg "-DCADFIT_NANOFLANN_INCLUDE_DIR=${NANOFLANN_DIR}")
endif()
# The consumer is built as a user would ship it (Release): compiling the example costs the same
# at -O0 and -O2 (~31 s), and its 24-start fit of the bunny runs in 0.5 s instead of 16 s.
set(build_type -DCMAKE_BUILD_TYPE=Release)
if(MODE STREQUAL "find_package")
  run(${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR}/cadfit-build -G ${GENERATOR}
      -DCADFIT_BUILD_TESTS=OFF -DCADFIT_BUILD_EXAMPLES=OFF -DCADFIT_BUILD_BENCH=OFF
      -DCMAKE_INSTALL_PREFIX=${WORK_DIR}/prefix ${nanoflann_arg})
  run(${CMAKE_COMMAND} --install ${WORK_DIR}/cadfit-build)
  if(NOT EXISTS ${WORK_DIR}/prefix/share/cmake/cadfit/cadfitConfigVersion.cmake)
    message(FATAL_ERROR "install did not write cadfitConfigVersion.cmake")
  endif()
  run(${CMAKE_COMMAND} -S ${WORK_DIR}/project -B ${WORK_DIR}/build -G ${GENERATOR}
      -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCADFIT_CONSUMER_MODE=find_package ${build_type})
else()
  run(${CMAKE_COMMAND} -S ${WORK_DIR}/project -B ${WORK_DIR}/build -G ${GENERATOR}
      -DCADFIT_SOURCE_DIR=${SOURCE_DIR} -DCADFIT_CONSUMER_MODE=add_subdirectory ${nanoflann_arg}
      ${build_type})
endif()
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
# The usage example fits a real mesh to a real scan (ARGS: MESH;SCAN from ../shared/data).
set(have_data TRUE)
foreach(f ${ARGS})
  if(NOT EXISTS ${f})
    set(have_data FALSE)
  endif()
endforeach()
if(NOT ARGS OR NOT have_data)
  if("$ENV{CI}" STREQUAL "true")
    message(FATAL_ERROR "consumer: shared data absent under CI: ${ARGS}")
  endif()
  message(WARNING "consumer: shared data absent (${ARGS}); built, not run")
else()
  run(${WORK_DIR}/build/consumer ${ARGS})
endif()
message(STATUS "consumer (${MODE}) built and ran")
