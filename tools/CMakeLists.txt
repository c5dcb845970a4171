# tools: ncs-bounds, ncs-check, ncs-summarize, ncs-inject (the launcher itself is tools/ncs, an entry
# over the package tools/ncslib; ncs-record is in recorder/, ncs-sim in sim/).
find_package(nlohmann_json 3 REQUIRED)  # Debian nlohmann-json3-dev: ncs-check's and ncs-bounds' JSON output
ncs_process(bounds SOURCES bounds_main.cpp LIBS nlohmann_json::nlohmann_json)
# ncs-summarize: summary.json of a run folder from its CSV files (an interrupted run too).
ncs_process(summarize SOURCES summarize_main.cpp)
ncs_process(check SOURCES check_main.cpp LIBS nlohmann_json::nlohmann_json)
install(PROGRAMS ncs DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ncslib/ DESTINATION ${CMAKE_INSTALL_DATADIR}/ncs/tools/ncslib FILES_MATCHING PATTERN "*.py")
install(FILES plot.py sweep_plot.py DESTINATION ${CMAKE_INSTALL_DATADIR}/ncs/tools OPTIONAL)
install(DIRECTORY live/ DESTINATION ${CMAKE_INSTALL_DATADIR}/ncs/tools/live)  # the live view page (docs/LIVE.md)
add_subdirectory(bench)
# ncs-inject: publishes bad samples on a running loop's topics (tests/integration/test_bad_input.py).
ncs_process(inject NOINSTALL SOURCES inject_main.cpp)
# ncs-intruder: an attacker without or with stolen credentials (tests/integration/test_security.py).
ncs_process(intruder NOINSTALL SOURCES intruder_main.cpp LIBS nlohmann_json::nlohmann_json)
add_subdirectory(cyclone)
# ncs-mcap: OUT/run.mcap from a run's CSV files (export) or from its processes' fragments (merge).
ncs_process(mcap SOURCES mcap_main.cpp)
