# frmdem_add_plugin(<kind> <name> SOURCES ...): builds frmdem-<kind>-<name>.so
# into the plugin folder next to the executable's lib dir (listed in the
# global property FRMDEM_PLUGIN_TARGETS), or into OUTPUT_DIR.
function(frmdem_add_plugin kind name)
  cmake_parse_arguments(P "" "OUTPUT_DIR" "SOURCES" ${ARGN})
  set(target frmdem-${kind}-${name})
  add_library(${target} MODULE ${P_SOURCES})
  target_link_libraries(${target} PRIVATE frmdem::frmdem)
  set_target_properties(${target} PROPERTIES PREFIX "" CXX_VISIBILITY_PRESET hidden
                                             VISIBILITY_INLINES_HIDDEN ON)
  if(P_OUTPUT_DIR)
    set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${P_OUTPUT_DIR})
  else()
    set_target_properties(${target} PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${FRMDEM_PLUGIN_DIR})
    install(TARGETS ${target} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/frmdem/plugins)
    set_property(GLOBAL APPEND PROPERTY FRMDEM_PLUGIN_TARGETS ${target})
  endif()
endfunction()
