# The external controller in C with Eclipse Cyclone DDS (docs/EXTERNAL.md), and a state reader.
# Built with the emulator when CycloneDDS is installed (Debian: cyclonedds-dev cyclonedds-tools),
# or on its own:  cmake -S examples/cyclone_controller -B build-cyclone && cmake --build build-cyclone
cmake_minimum_required(VERSION 3.22)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  project(ncs_cyclone_example LANGUAGES C)
  set(NCS_IDL_FILE ${CMAKE_CURRENT_SOURCE_DIR}/../../idl/ncs.idl CACHE FILEPATH "idl/ncs.idl of the emulator")
else()
  enable_language(C)
  set(NCS_IDL_FILE ${CMAKE_SOURCE_DIR}/idl/ncs.idl)
endif()
find_package(CycloneDDS REQUIRED)

# The types from the emulator's IDL, unchanged, by Cyclone's own IDL compiler (idlc).
idlc_generate(TARGET ncs_cyclone_types FILES ${NCS_IDL_FILE} WARNINGS no-implicit-extensibility)

add_executable(ncs-example-cyclone-controller controller.c)
target_include_directories(ncs-example-cyclone-controller PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../law)
target_link_libraries(ncs-example-cyclone-controller PRIVATE ncs_cyclone_types CycloneDDS::ddsc m)
add_executable(ncs-example-cyclone-reader state_reader.c)
target_link_libraries(ncs-example-cyclone-reader PRIVATE ncs_cyclone_types CycloneDDS::ddsc)
foreach(t ncs-example-cyclone-controller ncs-example-cyclone-reader)
  set_target_properties(${t} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
  target_compile_options(${t} PRIVATE -Wall -Wextra)
endforeach()
