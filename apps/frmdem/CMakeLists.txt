file(GLOB FRMDEM_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(frmdem-cli ${FRMDEM_APP_SOURCES})
set_target_properties(frmdem-cli PROPERTIES OUTPUT_NAME frmdem)
target_link_libraries(frmdem-cli PRIVATE frmdem::frmdem CLI11::CLI11 fmt::fmt OpenMP::OpenMP_CXX)
target_compile_definitions(frmdem-cli PRIVATE FRMDEM_VERSION="${PROJECT_VERSION}")
# Every plugin is built with the app, so `frmdem plugins` finds them next to it.
get_property(_plugin_targets GLOBAL PROPERTY FRMDEM_PLUGIN_TARGETS)
if(_plugin_targets)
  add_dependencies(frmdem-cli ${_plugin_targets})
endif()
# The Python tools (campaign figures) live in share/frmdem/tools beside bin/,
# in the build tree as after `make install`, where the app looks for them.
file(GLOB FRMDEM_TOOLS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tools/*.py)
add_custom_target(frmdem-tools ALL
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/share/frmdem/tools
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${FRMDEM_TOOLS} ${CMAKE_BINARY_DIR}/share/frmdem/tools
  DEPENDS ${FRMDEM_TOOLS}
  COMMENT "Copying the Python tools")
add_dependencies(frmdem-cli frmdem-tools)
install(TARGETS frmdem-cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${FRMDEM_TOOLS} DESTINATION ${CMAKE_INSTALL_DATADIR}/frmdem/tools)
