# The external controller in C++ with Fast DDS 2.9 (docs/EXTERNAL.md). Built with the emulator
# (its generated types, ncs_idl), or on its own (types generated here by fastddsgen):
#   cmake -S examples/fastdds_controller -B build-fastdds && cmake --build build-fastdds
cmake_minimum_required(VERSION 3.22)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  project(ncs_fastdds_example LANGUAGES CXX)
  set(CMAKE_CXX_STANDARD 17)
  find_package(fastcdr REQUIRED)
  find_package(fastrtps 2.9 REQUIRED)
  find_program(FASTDDSGEN fastddsgen REQUIRED)
  set(NCS_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. CACHE PATH "the emulator's source tree (idl/, common/profiles/)")
  set(GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
  add_custom_command(OUTPUT ${GEN}/ncs.cxx ${GEN}/ncsPubSubTypes.cxx
    COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN}
    COMMAND ${FASTDDSGEN} -replace -cs -d ${GEN} ${NCS_ROOT}/idl/ncs.idl
    DEPENDS ${NCS_ROOT}/idl/ncs.idl VERBATIM)
  add_library(ncs_idl STATIC ${GEN}/ncs.cxx ${GEN}/ncsPubSubTypes.cxx)
  target_include_directories(ncs_idl PUBLIC ${GEN})
  target_link_libraries(ncs_idl PUBLIC fastrtps fastcdr)
else()
  set(NCS_ROOT ${CMAKE_SOURCE_DIR})
endif()
add_executable(ncs-example-fastdds-controller controller.cpp)
target_include_directories(ncs-example-fastdds-controller PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../law)
target_link_libraries(ncs-example-fastdds-controller PRIVATE ncs_idl fastrtps fastcdr)
# The default transport: the emulator's loopback profile (override with --profiles or
# FASTRTPS_DEFAULT_PROFILES_FILE).
target_compile_definitions(ncs-example-fastdds-controller PRIVATE
  NCS_LOOPBACK_PROFILE="${NCS_ROOT}/common/profiles/ncs_loopback.xml")
target_compile_options(ncs-example-fastdds-controller PRIVATE -Wall -Wextra)
