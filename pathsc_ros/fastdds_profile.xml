<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for Path-SC ROS on one host (selected through FASTRTPS_DEFAULT_PROFILES_FILE
  when ROS_AUTOMATIC_DISCOVERY_RANGE is LOCALHOST, the default; fastdds_profile_network.xml
  otherwise).
  The default 512 KB shared-memory segment dropped 0.4-4 % of 421 KB Image tiles under
  16-topic bursts even with RELIABLE QoS; a 32 MB segment dropped none. UDPv4 stays enabled
  so that processes still discover each other, and its interface whitelist binds every port a
  participant listens on to 127.0.0.1: without it, discovery was LOCALHOST but the unicast
  ports were bound on 0.0.0.0, reachable from any host. (rmw_fastrtps's LOCALHOST mode still
  opens two send-only sockets on ephemeral ports, one on 0.0.0.0 and one on the host's
  address; nothing listens on them. See tests/test_platform_environment.py.)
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
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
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
