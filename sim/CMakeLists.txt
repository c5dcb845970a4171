# ncs-sim: the in-process reference run (sim/reference_run.cpp is part of ncs_core: the same
# units as the processes, composed in one loop).
ncs_process(sim SOURCES sim_main.cpp)
