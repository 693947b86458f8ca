# What every test executable shares (included when FRMDEM_BUILD_TESTS is on,
# before plugins/ so that each plugin folder can build its own test).

# frmdem_test/*.hpp (tests/support): the real plugins from the build tree.
add_library(frmdem_test_support INTERFACE)
target_include_directories(frmdem_test_support INTERFACE ${PROJECT_SOURCE_DIR}/tests/support)
target_link_libraries(frmdem_test_support INTERFACE frmdem::frmdem GTest::gtest)
target_compile_definitions(frmdem_test_support INTERFACE
  FRMDEM_PLUGIN_DIR="${FRMDEM_PLUGIN_DIR}"
  FRMDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  FRMDEM_BINARY_DIR="${CMAKE_BINARY_DIR}")

# Tests that assert a time ratio run alone: under ctest -j2 the test in the
# other slot takes memory bandwidth, and the larger case of a scaling test
# pays more for it (NeighborScaling measured 6.6x for 4x the particles that
# way, 3.6x alone). One list for every test executable.
set(FRMDEM_TIMED_TESTS "NeighborScaling.*:Breakage.EventCostDoesNotGrowWithSpecimenSize:Campaign.RunsTheMatrixComparesAndResumes:MembraneBoundary.BinnedDetectEqualsBruteForceOn3000Spheres")

# frmdem_discover_tests(<target>): each gtest of the executable as a ctest,
# the timed ones RUN_SERIAL.
function(frmdem_discover_tests target)
  gtest_discover_tests(${target} TEST_FILTER "-${FRMDEM_TIMED_TESTS}" DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  gtest_discover_tests(${target} TEST_FILTER "${FRMDEM_TIMED_TESTS}" DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endfunction()

# frmdem_add_plugin_test(<kind> <name> SOURCES ...): test-<kind>-<name>, the
# test executable of one plugin folder.
function(frmdem_add_plugin_test kind name)
  cmake_parse_arguments(P "" "" "SOURCES" ${ARGN})
  set(target test-${kind}-${name})
  add_executable(${target} ${P_SOURCES})
  target_link_libraries(${target} PRIVATE frmdem_test_support GTest::gtest_main)
  set_property(GLOBAL APPEND PROPERTY FRMDEM_PLUGIN_TEST_TARGETS ${target})
  frmdem_discover_tests(${target})
endfunction()
