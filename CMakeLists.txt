cmake_minimum_required(VERSION 3.20)
project(cadfit VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Header-only C++20 library that fits CAD models to 3D scans")

if(NOT DEFINED PROJECT_IS_TOP_LEVEL)
  string(COMPARE EQUAL "${CMAKE_SOURCE_DIR}" "${PROJECT_SOURCE_DIR}" PROJECT_IS_TOP_LEVEL)
endif()

option(CADFIT_BUILD_TESTS "Build cadfit's tests" ${PROJECT_IS_TOP_LEVEL})
option(CADFIT_BUILD_EXAMPLES "Build cadfit's example programs" ${PROJECT_IS_TOP_LEVEL})
option(CADFIT_BUILD_BENCH "Build cadfit's Google Benchmark programs" ${PROJECT_IS_TOP_LEVEL})
option(CADFIT_INSTALL "Generate cadfit's install target" ${PROJECT_IS_TOP_LEVEL})
option(CADFIT_WARNINGS_AS_ERRORS "Treat warnings as errors in cadfit's own targets" OFF)
option(CADFIT_SANITIZE "Build cadfit's own targets with ASan + UBSan" OFF)
option(CADFIT_NATIVE "Compile cadfit's own targets with -march=native" OFF)
option(CADFIT_OPENMP "Use OpenMP in cadfit's own targets when available" ON)

list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# Debian's nanoflann 1.4.3 calls itself 1.4.2: never ask for a version here.
# CADFIT_NANOFLANN_INCLUDE_DIR: a folder holding nanoflann.hpp (a vendored copy, another version)
# used instead of find_package; it goes before the system include directory. CI builds the
# search, ICP and consumer tests this way against nanoflann 1.5.5, 1.6.3 and 1.12.1.
set(CADFIT_NANOFLANN_INCLUDE_DIR "" CACHE PATH "Folder with nanoflann.hpp to use instead of find_package(nanoflann)")
if(CADFIT_NANOFLANN_INCLUDE_DIR)
  if(NOT EXISTS "${CADFIT_NANOFLANN_INCLUDE_DIR}/nanoflann.hpp")
    message(FATAL_ERROR "CADFIT_NANOFLANN_INCLUDE_DIR=${CADFIT_NANOFLANN_INCLUDE_DIR} has no nanoflann.hpp")
  endif()
  if(NOT TARGET nanoflann::nanoflann)
    add_library(nanoflann::nanoflann INTERFACE IMPORTED)
    set_target_properties(nanoflann::nanoflann PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${CADFIT_NANOFLANN_INCLUDE_DIR}")
  endif()
  file(STRINGS "${CADFIT_NANOFLANN_INCLUDE_DIR}/nanoflann.hpp" _cadfit_nf_version
       REGEX "^#define NANOFLANN_VERSION")
  message(STATUS "cadfit: nanoflann from ${CADFIT_NANOFLANN_INCLUDE_DIR} (${_cadfit_nf_version})")
else()
  find_package(nanoflann REQUIRED)
endif()

add_library(cadfit INTERFACE)
add_library(cadfit::cadfit ALIAS cadfit)
target_compile_features(cadfit INTERFACE cxx_std_20)
target_include_directories(cadfit INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cadfit INTERFACE Eigen3::Eigen nanoflann::nanoflann)

if(CADFIT_BUILD_TESTS OR CADFIT_BUILD_EXAMPLES OR CADFIT_BUILD_BENCH)
  include(cadfit_project_options)
  # Procedural scenes (offices, table tops; `#include <cadfit/sim/...>`): test, demo and bench
  # data, not part of the installed library.
  add_library(cadfit_sim INTERFACE)
  target_include_directories(cadfit_sim INTERFACE ${PROJECT_SOURCE_DIR}/examples/sim)
  target_link_libraries(cadfit_sim INTERFACE cadfit::cadfit)
endif()

if(CADFIT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CADFIT_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(CADFIT_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(CADFIT_INSTALL)
  include(CMakePackageConfigHelpers)
  install(TARGETS cadfit EXPORT cadfitTargets)
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT cadfitTargets NAMESPACE cadfit::
          DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/cadfit)
  configure_package_config_file(cmake/cadfitConfig.cmake.in
    ${PROJECT_BINARY_DIR}/cadfitConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/cadfit)
  write_basic_package_version_file(${PROJECT_BINARY_DIR}/cadfitConfigVersion.cmake
    COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES ${PROJECT_BINARY_DIR}/cadfitConfig.cmake ${PROJECT_BINARY_DIR}/cadfitConfigVersion.cmake
          DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/cadfit)
endif()
