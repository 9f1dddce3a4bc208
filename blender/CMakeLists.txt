# The Blender add-on as the zip Blender installs (Preferences > Add-ons > Install, or
# `blender --command extension install-file` on 4.2+): build/blender/dragd3d_blender.zip, the
# package folder at the zip's top level. Python only: nothing is compiled.
file(GLOB _addon_files CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
  ${CMAKE_CURRENT_SOURCE_DIR}/dragd3d_blender/*.py ${CMAKE_CURRENT_SOURCE_DIR}/dragd3d_blender/*.toml)
set(DRAGD3D_BLENDER_ZIP ${CMAKE_CURRENT_BINARY_DIR}/dragd3d_blender.zip CACHE INTERNAL "the add-on's zip")
add_custom_command(OUTPUT ${DRAGD3D_BLENDER_ZIP}
  COMMAND ${CMAKE_COMMAND} -E tar cf ${DRAGD3D_BLENDER_ZIP} --format=zip ${_addon_files}
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  DEPENDS ${_addon_files}
  COMMENT "Zipping the Blender add-on (build/blender/dragd3d_blender.zip)")
add_custom_target(dragd3d_blender_zip ALL DEPENDS ${DRAGD3D_BLENDER_ZIP})
# `cmake --install` and the dragd3d .deb carry the zip: PREFIX/share/dragd3d/blender/.
install(FILES ${DRAGD3D_BLENDER_ZIP} DESTINATION ${CMAKE_INSTALL_DATADIR}/dragd3d/blender COMPONENT runtime)
