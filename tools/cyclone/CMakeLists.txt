# ncs-cyclone-intruder: an attacker of another DDS vendor (Debian's cyclonedds-dev), for
# tests/integration/test_security.py. Built when CycloneDDS is found; the test fails (not skips)
# when the binary is missing.
find_package(CycloneDDS CONFIG QUIET)
find_program(NCS_IDLC idlc)
if(CycloneDDS_FOUND AND NCS_IDLC)
  enable_language(C)
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/gen)
  file(MAKE_DIRECTORY ${gen})
  add_custom_command(OUTPUT ${gen}/ncs.c ${gen}/ncs.h
    COMMAND ${NCS_IDLC} -f case-sensitive -l c -o ${gen} ${CMAKE_SOURCE_DIR}/idl/ncs.idl
    DEPENDS ${CMAKE_SOURCE_DIR}/idl/ncs.idl
    COMMENT "idlc (Cyclone DDS): C types of idl/ncs.idl")
  add_executable(ncs-cyclone-intruder intruder.c ${gen}/ncs.c)
  target_include_directories(ncs-cyclone-intruder PRIVATE ${gen})
  target_link_libraries(ncs-cyclone-intruder PRIVATE CycloneDDS::ddsc)
  set_target_properties(ncs-cyclone-intruder PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
else()
  message(STATUS "Cyclone DDS (cyclonedds-dev) not found: ncs-cyclone-intruder not built; test_security will fail")
endif()
