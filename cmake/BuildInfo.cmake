# What `dragd3d --version` reports about the build: the git commit of the source tree, written to
# a generated header that only app/version.cpp includes (a new commit recompiles one file). CMake
# re-runs when HEAD moves, so the commit stays current without a custom target on every build.
set(DRAGD3D_GIT_COMMIT "unknown")
find_package(Git QUIET)
if(GIT_FOUND AND EXISTS "${PROJECT_SOURCE_DIR}/.git")
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE _commit OUTPUT_STRIP_TRAILING_WHITESPACE
    RESULT_VARIABLE _rc ERROR_QUIET)
  if(_rc EQUAL 0 AND _commit)
    set(DRAGD3D_GIT_COMMIT "${_commit}")
    execute_process(COMMAND ${GIT_EXECUTABLE} status --porcelain --untracked-files=no
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE _dirty ERROR_QUIET)
    if(_dirty)
      string(APPEND DRAGD3D_GIT_COMMIT "-dirty")
    endif()
  endif()
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --git-dir --symbolic-full-name HEAD
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE _git OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  string(REPLACE "\n" ";" _git "${_git}")
  list(LENGTH _git _n)
  if(_n EQUAL 2)
    list(GET _git 0 _git_dir)
    list(GET _git 1 _ref)
    get_filename_component(_git_dir "${_git_dir}" ABSOLUTE BASE_DIR ${PROJECT_SOURCE_DIR})
    set_property(DIRECTORY ${PROJECT_SOURCE_DIR} APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${_git_dir}/HEAD")
    if(EXISTS "${_git_dir}/${_ref}")
      set_property(DIRECTORY ${PROJECT_SOURCE_DIR} APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${_git_dir}/${_ref}")
    endif()
  endif()
endif()
configure_file(${CMAKE_CURRENT_LIST_DIR}/build_info.h.in ${PROJECT_BINARY_DIR}/generated/dragd3d_build_info.h @ONLY)
