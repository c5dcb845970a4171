<?xml version="1.0" encoding="UTF-8" ?>
<!-- Cyclone DDS 0.10: loopback only, as the emulator's `loopback` transport. For your own Cyclone
     programs and tools joining a run on this host (docs/EXTERNAL.md):
       export CYCLONEDDS_URI=file://$PWD/examples/cyclone_controller/cyclone_loopback.xml
     UDPv4 on 127.0.0.1, no multicast, unicast discovery of participant indices 0..119 on
     127.0.0.1 (the emulator's participants use ids 0..63: dds.participant_range). -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>119</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
