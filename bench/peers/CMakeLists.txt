# bench_peers: cadfit, PCL and Open3D on the same problems in one process (CADFIT_BENCH_PEERS,
# off by default, not in CI; cmake/bench_peers.sh configures, builds and runs it). Debian 12:
# `apt-get install libpcl-dev libopen3d-dev`. Either peer may be missing: the target is built
# with the one found, and fails to configure only when neither is.
find_package(Open3D QUIET)
# Debian's VTK (which PCLConfig looks for) links MPI::MPI_C but does not find MPI itself.
enable_language(C)
find_package(MPI QUIET COMPONENTS C)
find_package(PCL QUIET COMPONENTS common io kdtree search features registration)
add_executable(bench_peers bench_peers.cpp)
target_include_directories(bench_peers PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/bench)
target_link_libraries(bench_peers PRIVATE cadfit::cadfit cadfit_project_options benchmark::benchmark)
# GCC 12 -Warray-bounds false positives inside Eigen's SSE float code that PCL's headers
# instantiate (xmmintrin.h: "partly outside array bounds of Matrix<float, 3, 1>").
target_compile_options(bench_peers PRIVATE -Wno-array-bounds)
target_compile_definitions(bench_peers PRIVATE CADFIT_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
set(_cadfit_peers "")
if(Open3D_FOUND)
  target_link_libraries(bench_peers PRIVATE Open3D::Open3D)
  target_compile_definitions(bench_peers PRIVATE CADFIT_PEERS_OPEN3D=1)
  list(APPEND _cadfit_peers "Open3D ${Open3D_VERSION}")
endif()
if(PCL_FOUND)
  target_include_directories(bench_peers SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
  target_link_libraries(bench_peers PRIVATE ${PCL_LIBRARIES})
  target_compile_definitions(bench_peers PRIVATE CADFIT_PEERS_PCL=1 ${PCL_DEFINITIONS})
  list(APPEND _cadfit_peers "PCL ${PCL_VERSION}")
endif()
if(NOT _cadfit_peers)
  message(FATAL_ERROR "CADFIT_BENCH_PEERS: neither Open3D nor PCL was found (Debian: apt-get install libopen3d-dev libpcl-dev)")
endif()
message(STATUS "cadfit: bench_peers against ${_cadfit_peers}")
