# Each folder tests/<module>/ holds test_*.cpp files; they build into one executable
# cadfit_test_<module> (Catch2 2.x or 3.x) registered with CTest.
find_package(Catch2 REQUIRED)
option(CADFIT_HEADER_TESTS "Compile every public header in a translation unit of its own" ON)
# One translation unit per test executable (CMake's unity build): the files of a module share
# most of their template instantiations and headers, so compiling them once saves about a third
# of a sanitizer build (tests/camera: 88 -> 64 s CPU). Off by default, since an edit of one file
# then recompiles its whole module; the CI presets turn it on. File-local names must then be
# unique within a module (helpers shared by several files live in tests/support/).
option(CADFIT_UNITY_TESTS "Compile each test executable as one translation unit" OFF)

set(CADFIT_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Folder of the shared test data")

add_library(cadfit_test_support STATIC support/main.cpp)
target_include_directories(cadfit_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cadfit_test_support PUBLIC cadfit::cadfit cadfit_sim cadfit_project_options)
target_compile_definitions(cadfit_test_support PUBLIC CADFIT_DATA_DIR="${CADFIT_DATA_DIR}"
  CADFIT_TEST_BINARY_DIR="${CMAKE_CURRENT_BINARY_DIR}")
# Compatibility builds say which versions they mean to test; a test then checks that the headers
# compiled are those (cmake/run_compat.sh sets them).
set(CADFIT_EXPECT_NANOFLANN_VERSION "" CACHE STRING "NANOFLANN_VERSION the tests must see (e.g. 0x163)")
set(CADFIT_EXPECT_CATCH2_MAJOR "" CACHE STRING "Catch2 major version the tests must see (2 or 3)")
if(CADFIT_EXPECT_NANOFLANN_VERSION)
  target_compile_definitions(cadfit_test_support PUBLIC
    CADFIT_EXPECT_NANOFLANN_VERSION=${CADFIT_EXPECT_NANOFLANN_VERSION})
endif()
if(CADFIT_EXPECT_CATCH2_MAJOR)
  target_compile_definitions(cadfit_test_support PUBLIC CADFIT_EXPECT_CATCH2_MAJOR=${CADFIT_EXPECT_CATCH2_MAJOR})
endif()
message(STATUS "cadfit tests: Catch2 ${Catch2_VERSION}")
if(Catch2_VERSION VERSION_GREATER_EQUAL 3)
  target_link_libraries(cadfit_test_support PUBLIC Catch2::Catch2)
  target_compile_definitions(cadfit_test_support PUBLIC CADFIT_CATCH3=1)
else()
  target_link_libraries(cadfit_test_support PUBLIC Catch2::Catch2)
endif()

file(GLOB cadfit_test_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${cadfit_test_dirs})
  if(NOT IS_DIRECTORY ${dir})
    continue()
  endif()
  get_filename_component(module ${dir} NAME)
  if(EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
    continue()
  endif()
  file(GLOB sources CONFIGURE_DEPENDS ${dir}/test_*.cpp)
  if(NOT sources)
    continue()
  endif()
  add_executable(cadfit_test_${module} ${sources})
  if(CADFIT_UNITY_TESTS)
    set_target_properties(cadfit_test_${module} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  endif()
  target_link_libraries(cadfit_test_${module} PRIVATE cadfit_test_support)
  if(EXISTS ${dir}/extra.cmake)
    include(${dir}/extra.cmake)
  endif()
  # Cases tagged [heavy] (real frames and scans solved end to end: minutes under ASan) run in the
  # release builds only; the sanitizer build runs every other case of the same executable.
  if(CADFIT_SANITIZE)
    add_test(NAME ${module} COMMAND cadfit_test_${module} "~[heavy]")
  else()
    add_test(NAME ${module} COMMAND cadfit_test_${module})
  endif()
  set_tests_properties(${module} PROPERTIES TIMEOUT 900)
endforeach()

# Every public header compiles on its own: one syntax-only compile per header (the parse and
# template checks are the point; object code is not needed), with the project's warnings.
# Clang when it is installed: it parses these headers in about 60% of GCC's time
# (pipeline/planes.hpp: 16 vs 29 s), and every public header is then proven to build with a
# second compiler, warnings as errors. CADFIT_HEADER_TEST_COMPILER picks another.
find_program(CADFIT_CLANGXX NAMES clang++ clang++-14 clang++-15 clang++-16)
set(cadfit_header_compiler_default ${CMAKE_CXX_COMPILER})
if(CADFIT_CLANGXX)
  set(cadfit_header_compiler_default ${CADFIT_CLANGXX})
endif()
set(CADFIT_HEADER_TEST_COMPILER ${cadfit_header_compiler_default} CACHE FILEPATH
    "Compiler of the header-stands-alone checks (default: clang++ when found)")
if(CADFIT_HEADER_TESTS)
  message(STATUS "cadfit header checks: ${CADFIT_HEADER_TEST_COMPILER}")
  file(GLOB_RECURSE cadfit_headers RELATIVE ${PROJECT_SOURCE_DIR}/include CONFIGURE_DEPENDS
       ${PROJECT_SOURCE_DIR}/include/cadfit/*.hpp)
  get_target_property(nanoflann_includes nanoflann::nanoflann INTERFACE_INCLUDE_DIRECTORIES)
  get_target_property(eigen_includes Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
  set(header_flags -std=c++20 -fsyntax-only -Wall -Wextra -Wpedantic -Werror -I${PROJECT_SOURCE_DIR}/include)
  foreach(dir ${eigen_includes} ${nanoflann_includes})
    # The compiler's own /usr/include must stay last in its search order (#include_next).
    if(NOT dir STREQUAL "/usr/include")
      list(APPEND header_flags -isystem ${dir})
    endif()
  endforeach()
  set(header_stamps "")
  foreach(h ${cadfit_headers})
    string(MAKE_C_IDENTIFIER ${h} id)
    set(src ${CMAKE_CURRENT_BINARY_DIR}/headers/${id}.cpp)
    set(stamp ${CMAKE_CURRENT_BINARY_DIR}/headers/${id}.ok)
    file(CONFIGURE OUTPUT ${src} CONTENT "#include <${h}>\n#include <${h}>\n")
    add_custom_command(OUTPUT ${stamp}
      COMMAND ${CADFIT_HEADER_TEST_COMPILER} ${header_flags} ${src}
      COMMAND ${CMAKE_COMMAND} -E touch ${stamp}
      DEPENDS ${PROJECT_SOURCE_DIR}/include/${h} ${src}
      COMMENT "header stands alone: ${h}" VERBATIM)
    list(APPEND header_stamps ${stamp})
  endforeach()
  add_custom_target(cadfit_header_tests ALL DEPENDS ${header_stamps})
endif()

# Build-level tests: a consumer through find_package (after an install into a temporary prefix)
# and one through add_subdirectory. They build without cadfit's flags, so one build type runs
# them (the sanitizer preset turns them off).
option(CADFIT_CONSUMER_TESTS "Test building a downstream project (find_package and add_subdirectory)" ON)
if(CADFIT_CONSUMER_TESTS)
  add_test(NAME consumer_find_package
    COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_fp
            -DMODE=find_package -DGENERATOR=${CMAKE_GENERATOR} "-DARGS=${CADFIT_DATA_DIR}/stanford_bunny/reconstruction/bun_zipper_res2.ply;${CADFIT_DATA_DIR}/pcl/bun4.pcd" -DNANOFLANN_DIR=${CADFIT_NANOFLANN_INCLUDE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
  add_test(NAME consumer_add_subdirectory
    COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_sub
            -DMODE=add_subdirectory -DGENERATOR=${CMAKE_GENERATOR} "-DARGS=${CADFIT_DATA_DIR}/stanford_bunny/reconstruction/bun_zipper_res2.ply;${CADFIT_DATA_DIR}/pcl/bun4.pcd" -DNANOFLANN_DIR=${CADFIT_NANOFLANN_INCLUDE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
  set_tests_properties(consumer_find_package consumer_add_subdirectory PROPERTIES TIMEOUT 600)
  set_tests_properties(consumer_find_package consumer_add_subdirectory PROPERTIES COST 60)
endif()
