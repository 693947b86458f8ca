include(${PROJECT_SOURCE_DIR}/cmake/FrmdemPlugin.cmake)
# One folder per plugin, named as in YAML: plugins/<folder>/<name>/*.cpp builds
# frmdem-<kind>-<name>.so, and its test_*.cpp (with FRMDEM_BUILD_TESTS) the test
# executable test-<kind>-<name>; adding a plugin touches no file outside its folder.
set(plugin_targets)
set(test_targets)
foreach(pair "criteria:criterion" "layouts:layout" "boundaries:boundary")
  string(REPLACE ":" ";" pair ${pair})
  list(GET pair 0 folder)
  list(GET pair 1 kind)
  file(GLOB dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*)
  foreach(dir ${dirs})
    if(IS_DIRECTORY ${dir})
      get_filename_component(name ${dir} NAME)
      file(GLOB srcs CONFIGURE_DEPENDS ${dir}/*.cpp)
      set(tests ${srcs})
      list(FILTER tests INCLUDE REGEX "/test_[^/]*\\.cpp$")
      list(FILTER srcs EXCLUDE REGEX "/test_[^/]*\\.cpp$")
      if(srcs)
        frmdem_add_plugin(${kind} ${name} SOURCES ${srcs})
        list(APPEND plugin_targets frmdem-${kind}-${name})
        if(tests AND FRMDEM_BUILD_TESTS)
          frmdem_add_plugin_test(${kind} ${name} SOURCES ${tests})
          list(APPEND test_targets test-${kind}-${name})
        endif()
      endif()
    endif()
  endforeach()
endforeach()

# A plugin's test loads it, and may compare it with others (dfm for the
# layouts), from the plugin folder of the build.
foreach(t ${test_targets})
  add_dependencies(${t} ${plugin_targets})
endforeach()

# The names of the plugins, rewritten only when the set changes: a test that
# lists the plugins when it is built depends on it, so it is linked (and
# lists them) again when a plugin is added or removed.
list(JOIN plugin_targets "\n" names)
file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/plugin-targets.txt CONTENT "${names}\n")
set_property(GLOBAL PROPERTY FRMDEM_PLUGIN_LIST_FILE ${CMAKE_CURRENT_BINARY_DIR}/plugin-targets.txt)
