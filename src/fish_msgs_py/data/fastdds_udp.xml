<?xml version="1.0" encoding="UTF-8"?>
<!--
  UDPv4 only, with 4 MB socket buffers, for every participant (FISH_DDS_UDP_ONLY=1).

  For "hosts" that share one machine's /dev/shm, such as network namespaces or containers
  standing in for the computers of a rig: Fast DDS would take them for one host and move the
  data over shared memory, past the network under test. Real separate hosts need none of
  this: fastdds_profile.xml carries frames over shared memory on a host and UDP between
  hosts.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>robofish_udp_large</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="robofish_udp_participant" is_default_profile="true">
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
        <transport_id>robofish_udp_large</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
