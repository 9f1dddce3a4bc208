# One GoogleTest executable per module (tests/<module>/*_test.cpp), labelled with the module name.
# Test data: DRAGD3D_SHARED_DIR (../shared) and DRAGD3D_DATA_DIR (CGAL meshes from the setup);
# tests that need them skip with a message when they are absent.
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(dragd3d_test_support STATIC support/test_main.cpp support/fixtures.cpp support/gradcheck.cpp support/mesh_gen.cpp)
target_include_directories(dragd3d_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(dragd3d_test_support PUBLIC GTest::gtest GTest::gmock dragd3d_core dragd3d_torch Eigen3::Eigen)
# The paths only fixtures.cpp sees (shared_dir(), data_dir(), dragd3d_binary(), source_dir()), so
# every other test object is the same in any clone and ccache shares it between them.
set_source_files_properties(support/fixtures.cpp PROPERTIES COMPILE_DEFINITIONS
  "DRAGD3D_SHARED_DIR=\"${DRAGD3D_SHARED_DIR}\";DRAGD3D_DATA_DIR=\"${DRAGD3D_DATA_DIR}\";DRAGD3D_BINARY=\"$<TARGET_FILE:dragd3d>\";DRAGD3D_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\"")
dragd3d_warnings(dragd3d_test_support)
dragd3d_torch_pch(dragd3d_test_support)

# dragd3d_test_module(NAME [SERIAL] DEPS...): SERIAL for tests that measure the machine's load,
# which CTest then runs alone.
# The tests run at a fixed thread count (the machine's), not with adaptive threads: they compare
# results of separate runs byte for byte, and a prior's result depends on the count, which
# adaptive threads would make depend on what else CTest runs. tests/load tests the adaptive mode.
cmake_host_system_information(RESULT DRAGD3D_TEST_THREADS QUERY NUMBER_OF_LOGICAL_CORES)

function(dragd3d_test_module name)
  cmake_parse_arguments(PARSE_ARGV 1 _m "SERIAL" "" "")
  file(GLOB _tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}/*.cpp)
  if(NOT _tests)
    return()
  endif()
  add_executable(${name}_tests ${_tests})
  target_link_libraries(${name}_tests PRIVATE dragd3d_test_support ${_m_UNPARSED_ARGUMENTS})
  dragd3d_warnings(${name}_tests)
  dragd3d_torch_pch(${name}_tests)  # for its sources that include <torch/torch.h>
  set(_serial)
  if(_m_SERIAL)
    set(_serial RUN_SERIAL TRUE)
  endif()
  # PROPERTIES comes last: it takes every argument up to the next keyword of gtest_discover_tests.
  gtest_discover_tests(${name}_tests DISCOVERY_TIMEOUT 120 WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
    PROPERTIES LABELS ${name} ${_serial} ENVIRONMENT DRAGD3D_THREADS=${DRAGD3D_TEST_THREADS})
endfunction()

dragd3d_test_module(core dragd3d_core)
dragd3d_test_module(mesh dragd3d_mesh)
dragd3d_test_module(geometry dragd3d_geometry)
dragd3d_test_module(render dragd3d_render)
dragd3d_test_module(diffusion dragd3d_diffusion nlohmann_json::nlohmann_json)
dragd3d_test_module(deform dragd3d_deform)
dragd3d_test_module(baseline dragd3d_baseline)
dragd3d_test_module(metrics dragd3d_metrics)
dragd3d_test_module(job dragd3d_job)
dragd3d_test_module(serve dragd3d_serve dragd3d_httplib nlohmann_json::nlohmann_json)
if(TARGET serve_tests)
  add_dependencies(serve_tests dragd3d)  # upload_token_test.cpp starts `dragd3d serve`
endif()
# Issue 34's attacks on a real server (docs/serve.md "Security"); label security. SERIAL: two of
# them time answers, which tests running beside them would slow.
dragd3d_test_module(security SERIAL dragd3d_serve dragd3d_httplib nlohmann_json::nlohmann_json)
if(TARGET security_tests)
  add_dependencies(security_tests dragd3d)  # token_test.cpp starts `dragd3d serve`
endif()
dragd3d_test_module(e2e dragd3d_mesh dragd3d_render dragd3d_diffusion nlohmann_json::nlohmann_json dragd3d_job)
if(TARGET e2e_tests)
  add_dependencies(e2e_tests dragd3d)
endif()
dragd3d_test_module(load SERIAL dragd3d_core)  # adaptive threads under a competing process
if(TARGET load_tests)
  add_dependencies(load_tests dragd3d)
endif()

# The install tree and the .deb, as a library user and a package user meet them.
add_test(NAME package.consumer
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package/consumer_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
add_test(NAME package.deb
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package/deb_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${DRAGD3D_DATA_DIR})
set_tests_properties(package.consumer package.deb PROPERTIES LABELS package TIMEOUT 600)
set_tests_properties(package.deb PROPERTIES SKIP_RETURN_CODE 77)

# The browser editor end to end: playwright-core (web/node_modules) driving Debian's chromium
# (web/test/editor_test.mjs), on a copy of a CGAL demo mesh the setup extracts, plus the chair case
# when ../shared exists. Skipped (exit 77, with the reason) without chromium or node_modules.
# One browser test at a time (RESOURCE_LOCK), started first (COST: their seconds on 2 cores) beside
# the other tests: run alone (RUN_SERIAL) their 260 s left a core idle and the suite took 17 min.
find_program(DRAGD3D_NODE node)
if(DRAGD3D_NODE)
  add_test(NAME web.editor COMMAND ${DRAGD3D_NODE} ${PROJECT_SOURCE_DIR}/web/test/editor_test.mjs
    --binary $<TARGET_FILE:dragd3d> --root ${DRAGD3D_DATA_DIR}/cgal/meshes --out ${CMAKE_CURRENT_BINARY_DIR}/web_editor)
  set_tests_properties(web.editor PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 900 RESOURCE_LOCK browser COST 40)
  # The editor as a new user meets it (issue 29): one case per point, real mouse and key events.
  add_test(NAME web.editor_ux COMMAND ${DRAGD3D_NODE} ${PROJECT_SOURCE_DIR}/web/test/editor_ux_test.mjs
    --binary $<TARGET_FILE:dragd3d> --root ${DRAGD3D_DATA_DIR}/cgal/meshes --out ${CMAKE_CURRENT_BINARY_DIR}/web_editor_ux)
  set_tests_properties(web.editor_ux PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 900 RESOURCE_LOCK browser COST 110)
  # The editor's findings of issue 37, one case per row (a textured mesh the test writes).
  add_test(NAME web.editor_findings COMMAND ${DRAGD3D_NODE} ${PROJECT_SOURCE_DIR}/web/test/editor_findings_test.mjs
    --binary $<TARGET_FILE:dragd3d> --root ${DRAGD3D_DATA_DIR}/cgal/meshes --out ${CMAKE_CURRENT_BINARY_DIR}/web_editor_findings)
  set_tests_properties(web.editor_findings PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 900 RESOURCE_LOCK browser COST 110)
  # The page's pure logic (face-set runs, G / R / S maths, undo history) and its modules' layers
  # (no import cycle, no import upwards) under `node --test`.
  add_test(NAME web.unit COMMAND ${DRAGD3D_NODE} --test ${PROJECT_SOURCE_DIR}/web/test/unit/)
  set_tests_properties(web.unit PROPERTIES LABELS web TIMEOUT 120)
endif()

# `dragd3d batch`: the ablation grid's summary.html in chromium (web/test/batch_summary_test.mjs; the
# chair case when ../shared exists, else the elephant example), and a real single-node Slurm
# (tests/batch/: slurmctld, slurmd and munged started and stopped by the test). Skipped (77) without
# chromium / playwright-core, or without slurm-wlm and munge.
if(DRAGD3D_NODE)
  add_test(NAME web.batch_summary COMMAND ${DRAGD3D_NODE} ${PROJECT_SOURCE_DIR}/web/test/batch_summary_test.mjs
    --binary $<TARGET_FILE:dragd3d> --spec ${PROJECT_SOURCE_DIR}/examples/elephant_trunk.json
    --out ${CMAKE_CURRENT_BINARY_DIR}/batch_summary)
  set_tests_properties(web.batch_summary PROPERTIES LABELS "web;batch" SKIP_RETURN_CODE 77 TIMEOUT 600 RESOURCE_LOCK browser)
endif()
add_test(NAME batch.slurm_harness COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/batch/slurm_harness_test.sh)
add_test(NAME batch.slurm COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/batch/slurm_batch_test.sh $<TARGET_FILE:dragd3d> ${DRAGD3D_DATA_DIR})
set_tests_properties(batch.slurm_harness batch.slurm PROPERTIES LABELS "batch;slurm" SKIP_RETURN_CODE 77 TIMEOUT 600)

# scripts/test.sh runs every phase even when one fails, then exits non-zero (stub cmake/ctest).
add_test(NAME scripts.test_sh COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_sh_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(scripts.test_sh PROPERTIES LABELS scripts TIMEOUT 60)

# The Python module's pytest files (label python; skipped at configure time without the module).
add_subdirectory(python)

# The script tests run the CLI at the same fixed thread count as the GoogleTest modules.
get_property(_script_tests DIRECTORY PROPERTY TESTS)
if(_script_tests)
  set_tests_properties(${_script_tests} PROPERTIES ENVIRONMENT DRAGD3D_THREADS=${DRAGD3D_TEST_THREADS})
endif()

# The Blender add-on in Debian's Blender, headless (tests/blender/README in run_blender_test.py).
add_subdirectory(blender)
