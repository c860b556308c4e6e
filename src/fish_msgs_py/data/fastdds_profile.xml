<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the robofish suite (loaded by every node unless you set your own
  FASTDDS_DEFAULT_PROFILES_FILE / FASTRTPS_DEFAULT_PROFILES_FILE).

  Why: Fast DDS's default shared-memory segment is 0.5 MB, smaller than one 640 x 480 rgb8
  frame (0.9 MB) or a 1280 x 720 one (2.8 MB). Larger messages fall back to fragmented UDP,
  where best-effort camera frames at 30 Hz are mostly lost (measured: 29 of 90 at 640 x 480,
  2 of 90 at 1280 x 720). A 32 MB segment carries them whole; UDP stays for discovery and for
  other hosts. Only the participants that carry frames load this file (fish_msgs_py.dds).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>robofish_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <maxMessageSize>16777216</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <!-- 4 MB socket buffers: a frame that crosses to another host goes over UDP, and the
           system's default buffers (smaller than one frame) lost 44 % of them. Linux grants
           at most net.core.rmem_max / wmem_max (fish up with network on says when that is less) -->
      <transport_id>robofish_udp</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="robofish_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <!-- announce every 0.25 s (Fast DDS: 3 s): a program that joins (fish gait, fish
               estop, fish pilot) finds a running node's services within 0.25 s; with 3 s it
               waited up to 3 s for the node's next announcement, 1 run in 2 here -->
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
      <userTransports>
        <transport_id>robofish_shm</transport_id>
        <transport_id>robofish_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
