# Every bench/bench_*.cpp is one Google Benchmark program.
find_package(benchmark REQUIRED)
file(GLOB cadfit_bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${cadfit_bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE cadfit::cadfit cadfit_sim cadfit_project_options benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE CADFIT_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
endforeach()
# bench_pipelines runs the demo's solvers and scoring (examples/common/rgbd_common.hpp, header-only).
target_include_directories(bench_pipelines PRIVATE ${PROJECT_SOURCE_DIR}/examples/common)
# cadfit beside PCL and Open3D (bench/peers; off by default, not in CI; cmake/bench_peers.sh).
option(CADFIT_BENCH_PEERS "Build bench_peers: cadfit, PCL and Open3D on the same problems" OFF)
if(CADFIT_BENCH_PEERS)
  add_subdirectory(peers)
endif()
