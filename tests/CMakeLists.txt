find_package(GTest REQUIRED)
include(GoogleTest)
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
target_link_libraries(frmdem_tests PRIVATE frmdem::frmdem GTest::gtest GTest::gtest_main
                      nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX
                      VTK::CommonCore VTK::CommonDataModel VTK::IOXML VTK::IOXMLParser
                      OpenVDB::openvdb)  # test_voids reads the grids and the .vdb back
# Tests of the kernel's private pieces (the batched pair law) include them.
target_include_directories(frmdem_tests PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
target_compile_definitions(frmdem_tests PRIVATE
  FRMDEM_TEST_PLUGIN_DIR="${FRMDEM_TEST_PLUGIN_DIR}"
  FRMDEM_PLUGIN_DIR="${FRMDEM_PLUGIN_DIR}"
  FRMDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  FRMDEM_BINARY_DIR="${CMAKE_BINARY_DIR}")
if(test_plugin_targets)
  add_dependencies(frmdem_tests ${test_plugin_targets})
endif()
# Tests that assert a time ratio run alone: under ctest -j2 the test in the
# other slot takes memory bandwidth, and the larger case of a scaling test
# pays more for it (NeighborScaling measured 6.6x for 4x the particles that
# way, 3.6x alone).
set(FRMDEM_TIMED_TESTS "NeighborScaling.*:Breakage.EventCostDoesNotGrowWithSpecimenSize:Campaign.RunsTheMatrixComparesAndResumes:MembraneBoundary.BinnedDetectEqualsBruteForceOn3000Spheres")
gtest_discover_tests(frmdem_tests TEST_FILTER "-${FRMDEM_TIMED_TESTS}" DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
gtest_discover_tests(frmdem_tests TEST_FILTER "${FRMDEM_TIMED_TESTS}" DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
# The CLI tests run the app, the physics tests load the real plugins.
add_dependencies(frmdem_tests frmdem-cli)
# OpenVDB's template statics (tree type names, grid registry) must be the
# library's: with hidden visibility the test's own copies stay empty and
# openvdb::initialize() crashes.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/verification/test_voids.cpp
                            PROPERTIES COMPILE_OPTIONS "-fvisibility=default")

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
# An installed tree works on its own (plugins and tools found beside the binary).
add_test(NAME Install.TheInstalledFrmdemFindsItsPluginsAndTools
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
# docs/reference.md is what `frmdem schema --markdown` prints.
add_test(NAME Docs.ReferenceMatchesTheCode
         COMMAND sh -c "'$<TARGET_FILE:frmdem-cli>' schema --markdown | diff -u '${PROJECT_SOURCE_DIR}/docs/reference.md' -")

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
