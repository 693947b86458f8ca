# One folder per room (kernel, config, io, measure, run); see CONTRIBUTING.md.
file(GLOB_RECURSE FRMDEM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(frmdem SHARED ${FRMDEM_CORE_SOURCES})
add_library(frmdem::frmdem ALIAS frmdem)
# The core's whole API is public to plugins and the app.
set_target_properties(frmdem PROPERTIES CXX_VISIBILITY_PRESET default VISIBILITY_INLINES_HIDDEN OFF
                                        VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_include_directories(frmdem PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# The rooms' private headers: #include "kernel/lap.hpp".
target_include_directories(frmdem PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(frmdem
  PUBLIC Eigen3::Eigen yaml-cpp Boost::boost Boost::filesystem fmt::fmt nlohmann_json::nlohmann_json
  PRIVATE spdlog::spdlog OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS}
          VTK::CommonCore VTK::CommonDataModel VTK::IOXML VTK::IOXMLParser
          OpenVDB::openvdb)
target_compile_definitions(frmdem PRIVATE FRMDEM_VERSION="${PROJECT_VERSION}"
                                          FRMDEM_PLUGIN_RELDIR="../lib/frmdem/plugins")
install(TARGETS frmdem LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/frmdem DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# The vectorized pair law must round exactly as the scalar one: no fused
# multiply-adds in its AVX clones. sqrt as an instruction (errno is not read)
# and no FP traps assumed (none are enabled), so both sides of a select can be
# computed: without these two the loop does not vectorize.
set_source_files_properties(src/kernel/contact/pair_kernel.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off;-fno-math-errno;-fno-trapping-math")
