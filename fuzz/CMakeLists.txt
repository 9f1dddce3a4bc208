# libFuzzer targets for the OBJ, PLY and OFF readers (and glTF), and for the server's upload and
# material-library parsing (fuzz_upload, fuzz_mtl). Needs clang; configure with
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DDRAGD3D_BUILD_FUZZERS=ON \
#     -DDRAGD3D_BUILD_TESTS=OFF -DDRAGD3D_BUILD_BENCH=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo
# (or `cmake --preset fuzz`), build fuzz_obj fuzz_ply fuzz_off, and run e.g.
#   build-fuzz/fuzz/fuzz_ply -max_total_time=60 build-fuzz/fuzz/corpus/ply
# The mesh and core libraries are instrumented too (coverage + ASan + UBSan), so the fuzzer
# sees inside the readers; third-party libraries (tinyobjloader, tinygltf) are not.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "DRAGD3D_BUILD_FUZZERS needs clang: CC=clang CXX=clang++ cmake ... (see fuzz/CMakeLists.txt)")
endif()
set(_instrument -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
foreach(_lib dragd3d_core dragd3d_mesh)
  target_compile_options(${_lib} PRIVATE ${_instrument})
endforeach()
foreach(_reader obj ply off gltf)
  add_executable(fuzz_${_reader} fuzz_reader.cpp)
  target_compile_definitions(fuzz_${_reader} PRIVATE DRAGD3D_FUZZ_EXTENSION=".${_reader}")
  target_link_libraries(fuzz_${_reader} PRIVATE dragd3d_mesh)
  target_compile_options(fuzz_${_reader} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(fuzz_${_reader} PRIVATE -fsanitize=fuzzer,address,undefined)
  dragd3d_warnings(fuzz_${_reader})
endforeach()
# What the server parses from clients (issue 34): uploads and material libraries, through the
# server's own confinement. The few serve sources they need are compiled in (dragd3d_serve as a
# whole links LibTorch, whose headers clang cannot compile in C++20).
foreach(_target upload mtl)
  add_executable(fuzz_${_target} fuzz_upload.cpp ${PROJECT_SOURCE_DIR}/src/dragd3d/serve/uploads.cpp
                 ${PROJECT_SOURCE_DIR}/src/dragd3d/serve/file_access.cpp ${PROJECT_SOURCE_DIR}/src/dragd3d/serve/json_body.cpp)
  target_compile_definitions(fuzz_${_target} PRIVATE DRAGD3D_FUZZ_TARGET="${_target}")
  target_include_directories(fuzz_${_target} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(fuzz_${_target} PRIVATE dragd3d_mesh nlohmann_json::nlohmann_json)
  target_compile_options(fuzz_${_target} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(fuzz_${_target} PRIVATE -fsanitize=fuzzer,address,undefined)
  dragd3d_warnings(fuzz_${_target})
endforeach()
# A small seed corpus, generated (nothing from ../shared): build-fuzz/fuzz/corpus/<format>/.
add_custom_target(fuzz_seeds
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.sh ${CMAKE_CURRENT_BINARY_DIR}/corpus
  COMMENT "Writing the fuzz seed corpus")
