<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile for the demo, the tests and the benchmark (launch.py sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is already set).

  A 4 s plan at the 1 ms servo period is a JointTrajectory of about 770 kB. Fast DDS's
  default shared-memory segment (512 kB) cannot hold it, so it went over UDP in fragments and
  reached the subscriber 11-14 ms after it was published in one plan of ten (p50 0.7 ms).
  With an 8 MB segment every plan arrived within 4 ms (issue #6). UDP stays on 127.0.0.1
  only, as ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST asks; drop the interfaceWhiteList to
  reach other machines.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shared_memory_8mb</transport_id>
      <type>SHM</type>
      <segment_size>8388608</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="jerk_planner_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shared_memory_8mb</transport_id>
        <transport_id>udp_localhost</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
