# GoogleTest, frmdem_test_support and frmdem_discover_tests: cmake/FrmdemTest.cmake.
# Each plugin's own test is built from its folder (plugins/CMakeLists.txt);
# here are the kernel, I/O and run tests, and what every plugin of a kind must do.
include(${PROJECT_SOURCE_DIR}/cmake/FrmdemPlugin.cmake)

# Plugins that exist only for the loader tests, in their own folder so they
# never show up in `frmdem plugins`: plugins/<kind>/<name>.cpp builds
# frmdem-<kind>-<name>.so, named as a real plugin is.
set(FRMDEM_TEST_PLUGIN_DIR ${CMAKE_BINARY_DIR}/lib/frmdem/test-plugins)
file(GLOB test_plugin_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/plugins/*/*.cpp)
set(test_plugin_targets)
foreach(src ${test_plugin_srcs})
  get_filename_component(name ${src} NAME_WE)
  get_filename_component(dir ${src} DIRECTORY)
  get_filename_component(kind ${dir} NAME)
  frmdem_add_plugin(${kind} ${name} SOURCES ${src} OUTPUT_DIR ${FRMDEM_TEST_PLUGIN_DIR})
  list(APPEND test_plugin_targets frmdem-${kind}-${name})
endforeach()

file(GLOB test_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp
                                      ${CMAKE_CURRENT_SOURCE_DIR}/verification/*.cpp)
add_executable(frmdem_tests ${test_srcs})
target_link_libraries(frmdem_tests PRIVATE frmdem_test_support GTest::gtest_main
                      nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX
                      VTK::CommonCore VTK::CommonDataModel VTK::IOXML VTK::IOXMLParser
                      OpenVDB::openvdb)  # test_voids reads the grids and the .vdb back
# Tests of the kernel's private pieces (the batched pair law) include them.
target_include_directories(frmdem_tests PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
target_compile_definitions(frmdem_tests PRIVATE FRMDEM_TEST_PLUGIN_DIR="${FRMDEM_TEST_PLUGIN_DIR}")
if(test_plugin_targets)
  add_dependencies(frmdem_tests ${test_plugin_targets})
endif()
frmdem_discover_tests(frmdem_tests)
# The CLI tests run the app, the physics tests load the real plugins.
add_dependencies(frmdem_tests frmdem-cli)
# OpenVDB's template statics (tree type names, grid registry) must be the
# library's: with hidden visibility the test's own copies stay empty and
# openvdb::initialize() crashes.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/verification/test_voids.cpp
                            PROPERTIES COMPILE_OPTIONS "-fvisibility=default")

# What every plugin of a kind must do, over the plugins the registry finds.
# Its tests are listed per plugin when it is built, so it needs the plugins
# (and their tests) built first, and is linked again when the set of plugins
# changes (plugin-targets.txt).
file(GLOB kind_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kinds/*.cpp)
add_executable(frmdem_kind_tests ${kind_srcs})
target_link_libraries(frmdem_kind_tests PRIVATE frmdem_test_support GTest::gtest_main)
get_property(plugin_targets GLOBAL PROPERTY FRMDEM_PLUGIN_TARGETS)
get_property(plugin_test_targets GLOBAL PROPERTY FRMDEM_PLUGIN_TEST_TARGETS)
add_dependencies(frmdem_kind_tests ${plugin_targets} ${plugin_test_targets})
get_property(plugin_list GLOBAL PROPERTY FRMDEM_PLUGIN_LIST_FILE)
set_property(TARGET frmdem_kind_tests APPEND PROPERTY LINK_DEPENDS ${plugin_list})
frmdem_discover_tests(frmdem_kind_tests)

# Every example validates (keys, units, plugins, data files) without running:
# a key renamed in the code fails here, not in a user's hands.
file(GLOB example_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/*.yaml)
foreach(f ${example_files})
  get_filename_component(name ${f} NAME_WE)
  if(name MATCHES "campaign")  # a campaign: its run files are made and validated, nothing runs
    add_test(NAME Examples.check.${name}
             COMMAND $<TARGET_FILE:frmdem-cli> campaign ${f} --dry-run --quiet --out ${CMAKE_BINARY_DIR}/example-campaigns/${name}
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  else()
    add_test(NAME Examples.check.${name} COMMAND $<TARGET_FILE:frmdem-cli> check ${f}
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  endif()
endforeach()
# The plugin boundary's headers are those recorded with kPluginApiVersion
# (tools/plugin_api.py says what to do when they changed).
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME PluginApi.HeadersAreThoseRecordedWithTheVersion
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tools/plugin_api.py)
# No source file over 700 lines, no function over 150 (but the marked ones),
# no room including one above it, the docs within their size.
add_test(NAME House.SizesRoomsAndDocsWithinTheirLimits
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tools/house_check.py ${PROJECT_SOURCE_DIR})
# An installed tree works on its own (plugins and tools found beside the binary).
add_test(NAME Install.TheInstalledFrmdemFindsItsPluginsAndTools
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
# docs/reference.md is what `frmdem schema --markdown` prints.
add_test(NAME Docs.ReferenceMatchesTheCode
         COMMAND sh -c "'$<TARGET_FILE:frmdem-cli>' schema --markdown | diff -u '${PROJECT_SOURCE_DIR}/docs/reference.md' -")

# A new criterion plugin from its folder alone: written, built through the
# globs, tested, listed and run, then removed. While it runs the source tree
# and this build hold one more plugin, so it runs alone.
add_test(NAME Plugins.NewCriterionFromItsFolderAlone
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/acceptance/new_criterion_plugin.sh
                 ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(Plugins.NewCriterionFromItsFolderAlone PROPERTIES RUN_SERIAL TRUE TIMEOUT 1800)

# Long versions of the stability tests (docs/stability.md), outside the
# default suite: cmake -DFRMDEM_STRESS_TESTS=ON, then ctest -L stress.
if(FRMDEM_STRESS_TESTS)
  add_test(NAME stress.ConfigFuzz COMMAND frmdem_tests --gtest_filter=ConfigFuzz.*)
  set_tests_properties(stress.ConfigFuzz PROPERTIES LABELS stress TIMEOUT 3600
                       ENVIRONMENT FRMDEM_FUZZ_MUTANTS=4000)
  add_test(NAME stress.RepeatedBreakage COMMAND frmdem_tests --gtest_filter=RepeatedBreakage.*)
  set_tests_properties(stress.RepeatedBreakage PROPERTIES LABELS stress TIMEOUT 3600
                       ENVIRONMENT "FRMDEM_REPEATED_MS=8;FRMDEM_REPEATED_THETA=5")
  add_test(NAME stress.LongRun COMMAND frmdem_tests --gtest_filter=LongRun.*)
  set_tests_properties(stress.LongRun PROPERTIES LABELS stress TIMEOUT 7200
                       ENVIRONMENT "FRMDEM_LONG_SHEAR_STEPS=1000000;FRMDEM_LONG_INERTIAL=2e-4")
endif()
