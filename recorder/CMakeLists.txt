# ncs-record: the run's recorder (metadata, progress, summary; in real time and with
# recording.collect: observer also every sample of every topic).
ncs_process(record SOURCES record_main.cpp recorder_node.cpp)
