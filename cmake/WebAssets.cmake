# The editor's files for `dragd3d serve`, built into the binary (src/dragd3d/serve/web_assets.h):
# web/index.html, web/style.css, web/src/**.js at their own paths, and three.js with its
# controls from web/node_modules (`npm ci` in web/, run by scripts/setup.sh) under /vendor/.
# Without web/node_modules the table holds one page that says how to build the editor; the
# CONFIGURE_DEPENDS glob re-runs CMake when node_modules appears.
#   dragd3d_web_assets(OUT_VAR)   sets OUT_VAR to the generated source
function(dragd3d_web_assets out_var)
  set(web ${PROJECT_SOURCE_DIR}/web)
  set(three ${web}/node_modules/three)
  file(GLOB _present CONFIGURE_DEPENDS ${three}/package.json ${web}/index.html)
  set(pairs "")
  set(files "")
  if(EXISTS ${three}/build/three.module.js AND EXISTS ${web}/index.html)
    file(GLOB page CONFIGURE_DEPENDS ${web}/index.html ${web}/style.css)
    file(GLOB_RECURSE src CONFIGURE_DEPENDS ${web}/src/*.js)
    file(GLOB vendor ${three}/build/three.module.js ${three}/build/three.core.js)
    file(GLOB_RECURSE addons ${three}/examples/jsm/controls/*.js ${three}/examples/jsm/utils/*.js)
    foreach(f IN LISTS page src)
      file(RELATIVE_PATH r ${web} ${f})
      list(APPEND pairs "/${r}=${f}")
      list(APPEND files ${f})
    endforeach()
    foreach(f IN LISTS vendor addons)
      file(RELATIVE_PATH r ${web}/node_modules ${f})
      list(APPEND pairs "/vendor/${r}=${f}")
      list(APPEND files ${f})
    endforeach()
    set(DRAGD3D_WEB_EDITOR ON PARENT_SCOPE)
  else()
    message(STATUS "dragd3d serve: web/node_modules is missing, so the editor page is a placeholder "
                   "(scripts/setup.sh runs `npm ci` in web/)")
    set(DRAGD3D_WEB_EDITOR OFF PARENT_SCOPE)
  endif()
  set(list_file ${PROJECT_BINARY_DIR}/generated/web_assets.list)
  string(REPLACE ";" "\n" content "${pairs}")
  file(CONFIGURE OUTPUT ${list_file} CONTENT "${content}\n")
  set(gen ${PROJECT_BINARY_DIR}/generated/web_assets_data.cpp)
  add_custom_command(OUTPUT ${gen}
    COMMAND ${CMAKE_COMMAND} -DLIST=${list_file} -DOUT=${gen} -P ${PROJECT_SOURCE_DIR}/cmake/EmbedWebAssets.cmake
    DEPENDS ${files} ${list_file} ${PROJECT_SOURCE_DIR}/cmake/EmbedWebAssets.cmake
    COMMENT "Embedding the editor's files (web/) into dragd3d serve" VERBATIM)
  set(${out_var} ${gen} PARENT_SCOPE)
endfunction()
