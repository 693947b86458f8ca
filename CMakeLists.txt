cmake_minimum_required(VERSION 3.22)
project(frmdem VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Plugins and the core share one runtime; plugins hide everything but their entry.
set(CMAKE_CXX_VISIBILITY_PRESET hidden)
set(CMAKE_VISIBILITY_INLINES_HIDDEN ON)

option(FRMDEM_BUILD_TESTS "Build the test suite" ON)
option(FRMDEM_STRESS_TESTS "Also register the long stress tests (label stress: ctest -L stress)" OFF)
option(FRMDEM_NATIVE "Optimise for the build machine (-march=native)" OFF)

# All build outputs in two folders so the app finds plugins next to itself.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(FRMDEM_PLUGIN_DIR ${CMAKE_BINARY_DIR}/lib/frmdem/plugins)
include(GNUInstallDirs)
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")

list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED COMPONENTS filesystem)
find_package(yaml-cpp REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenMP REQUIRED)
find_package(VTK REQUIRED COMPONENTS CommonCore CommonDataModel IOXML IOXMLParser)
# Void fields (core/src/io/voids.cpp); the module brings TBB and Boost.Iostreams.
find_package(OpenVDB REQUIRED COMPONENTS openvdb)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(FRMDEM_NATIVE)
  add_compile_options(-march=native)
endif()

# Before plugins/: each plugin folder builds and registers its own test.
if(FRMDEM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  include(cmake/FrmdemTest.cmake)
endif()

add_subdirectory(core)
add_subdirectory(plugins)
add_subdirectory(apps/frmdem)

if(FRMDEM_BUILD_TESTS)
  add_subdirectory(tests)
endif()
