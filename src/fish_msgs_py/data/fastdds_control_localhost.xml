<?xml version="1.0" encoding="UTF-8"?>
<!--
  fastdds_control.xml for private (localhost) runs: UDPv4 on 127.0.0.1 only, no shared memory.

  Load it with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (fish_msgs_py.dds.use_suite_profile does
  both): under LOCALHOST, rmw_fastrtps 8.4 appends its own default SHM + UDPv4 transports to
  the profile's, so the participant would have shared memory again. This profile does what
  LOCALHOST does, by itself: only the loopback interface, no multicast (the initial peer
  127.0.0.1 replaces the multicast announcement), up to 32 participants on the host (as rmw's
  LOCALHOST). It discovers and is discovered by LOCALHOST participants (the image carriers).
  Why no SHM: see fastdds_control.xml.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>robofish_udp_lo</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="robofish_control_participant" is_default_profile="true">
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
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
      <userTransports>
        <transport_id>robofish_udp_lo</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
