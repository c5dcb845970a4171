// The loopback-only Cyclone DDS configuration of the examples (UDP on 127.0.0.1, no multicast,
// unicast discovery of the participants on this host); CYCLONEDDS_URI overrides it.
#ifndef NCS_EXAMPLES_CYCLONE_LOOPBACK_H
#define NCS_EXAMPLES_CYCLONE_LOOPBACK_H

static const char* LOOPBACK_CONFIG =
    "<CycloneDDS><Domain id=\"any\">"
    "<General><Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>119</MaxAutoParticipantIndex>"
    "<Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery>"
    "</Domain></CycloneDDS>";

#endif
