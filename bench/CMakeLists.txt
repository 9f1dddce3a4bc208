# Google Benchmark programs, one per bench/<module>_bench.cpp. Figures go to BENCHMARKS.md.
find_package(benchmark REQUIRED)
set(bench_deps_poisson_bench dragd3d_geometry)
file(GLOB _benches CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(_b ${_benches})
  get_filename_component(_name ${_b} NAME_WE)
  add_executable(${_name} ${_b} ${PROJECT_SOURCE_DIR}/tests/support/mesh_gen.cpp)
  target_include_directories(${_name} PRIVATE ${PROJECT_SOURCE_DIR}/src ${PROJECT_SOURCE_DIR}/tests)
  # A benchmark links only its module when bench_deps_<name> says so, else every module.
  if(DEFINED bench_deps_${_name})
    set(_deps ${bench_deps_${_name}})
  else()
    set(_deps dragd3d_deform dragd3d_render dragd3d_diffusion dragd3d_geometry dragd3d_mesh dragd3d_baseline)
  endif()
  target_link_libraries(${_name} PRIVATE benchmark::benchmark ${_deps} nlohmann_json::nlohmann_json)
  target_compile_definitions(${_name} PRIVATE DRAGD3D_SHARED_DIR="${DRAGD3D_SHARED_DIR}"
    DRAGD3D_DATA_DIR="${DRAGD3D_DATA_DIR}")
  dragd3d_warnings(${_name})
endforeach()
