<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for Path-SC ROS across hosts (selected through FASTRTPS_DEFAULT_PROFILES_FILE
  when ROS_AUTOMATIC_DISCOVERY_RANGE is not LOCALHOST): the loopback profile without its
  interface whitelist.
  The default 512 KB shared-memory segment dropped 0.4-4 % of 421 KB Image tiles under
  16-topic bursts even with RELIABLE QoS; a 32 MB segment dropped none. UDPv4 stays enabled
  so that processes on other hosts discover each other.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pathsc_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>pathsc_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pathsc_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pathsc_shm</transport_id>
        <transport_id>pathsc_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
