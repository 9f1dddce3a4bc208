# The Blender add-on (blender/dragd3d_blender) in Debian's Blender 3.4, headless: one Blender per
# case of addon_test.py (run_blender_test.py). Skipped (77) without Blender or the CGAL meshes.
# blender.manifest checks the 4.2+ extension manifest against its documented schema (no Blender
# >= 4.2 here).
find_package(Python3 COMPONENTS Interpreter REQUIRED)
find_program(DRAGD3D_BLENDER blender)
set(_run ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/run_blender_test.py
  --blender ${DRAGD3D_BLENDER} --zip ${DRAGD3D_BLENDER_ZIP} --binary $<TARGET_FILE:dragd3d>
  --data ${DRAGD3D_DATA_DIR}/cgal/meshes --out ${CMAKE_CURRENT_BINARY_DIR}/out)
foreach(_case edit live errors network scripting upload messages result orphan)
  add_test(NAME blender.${_case} COMMAND ${_run} ${_case})
  set_tests_properties(blender.${_case} PROPERTIES LABELS blender SKIP_RETURN_CODE 77 TIMEOUT 600)
endforeach()
# Blender with a window under Xvfb: the add-on's own timers on Blender's event loop (ui_test.py).
add_test(NAME blender.ui COMMAND ${_run} --window --timeout 300 --script ${CMAKE_CURRENT_SOURCE_DIR}/ui_test.py ui)
set_tests_properties(blender.ui PROPERTIES LABELS blender SKIP_RETURN_CODE 77 TIMEOUT 360)
# The latency benchmarks (BENCHMARKS.md): timed, so alone. blender.dense: Suzanne at ~1M triangles,
# click to first iteration and the longest main-loop hold.
foreach(_case bench dense)
  add_test(NAME blender.${_case} COMMAND ${_run} ${_case})
  set_tests_properties(blender.${_case} PROPERTIES LABELS "blender;bench" SKIP_RETURN_CODE 77 TIMEOUT 600 RUN_SERIAL TRUE)
endforeach()
add_test(NAME blender.manifest COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/manifest_test.py
  ${PROJECT_SOURCE_DIR}/blender/dragd3d_blender/blender_manifest.toml ${DRAGD3D_BLENDER_ZIP})
set_tests_properties(blender.manifest PROPERTIES LABELS blender)
