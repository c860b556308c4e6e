<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the robofish suite for participants that carry NO camera frames
  (fish-cpg, fish-servo-driver, fish-sim without camera, the `fish` CLIs: gait, estop, demo).

  Why: UDPv4 only, so the participant never opens a shared-memory port. Fast DDS 2.14 opens a
  peer's SHM port lazily, on the first send to it (e.g. the initial ACKNACK to a newly
  discovered writer), inside SharedMemGlobal::open_port_internal, which runs the port's
  healthy check and, when a listener's counter was just verified by a watchdog, sleeps
  healthy_check_timeout_ms / 3 = 333 ms, holding the port's interprocess mutex and, up the
  stack, the participant's send-resources mutex (RTPSParticipantImpl::sendSync). Every
  publish() of that participant (and of any other participant opening the same port) waits
  behind it: the ~330 ms freezes of a 50 Hz loop when participants join (issue 10).
  Small messages lose nothing over loopback UDP; participants that carry frames load
  fastdds_profile.xml (32 MB SHM + UDPv4) and still reach these ones over UDPv4.

  This file is for ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (network runs). Under LOCALHOST,
  rmw_fastrtps 8.4 appends its own default SHM + UDPv4 transports to any profile's, so
  private runs use fastdds_control_localhost.xml with the range set to SUBNET instead.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>robofish_udp</transport_id>
      <type>UDPv4</type>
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
      </builtin>
      <userTransports>
        <transport_id>robofish_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
