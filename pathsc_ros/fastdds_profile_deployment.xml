<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for Path-SC ROS across hosts over a lossy radio link (UAVs and UGV on
  separate machines). Selected with the dds-profile option of scripts/run_system, or
  through FASTRTPS_DEFAULT_PROFILES_FILE. Each setting and what it is for:

  * UDPv4 only: no shared memory, so two hosts (or two network namespaces, which share
    /dev/shm) never try to reach each other through a segment only one of them can read.
  * maxMessageSize 1400: Fast DDS splits every sample into RTPS fragments that fit one
    Ethernet frame (1500 bytes minus IP and UDP headers, with room for RTPS's own). With the
    default 64 KB datagrams the IP layer fragments each into ~45 frames, and losing any one of
    them loses the whole datagram, which only a heartbeat later asks for again: at 2 % loss a
    421 KB tile almost never arrived whole. With 1400-byte fragments a lost frame is one lost
    RTPS fragment, which the reader NACKs and the writer resends alone.
  * heartbeatPeriod 5 ms (default 3 s): a writer announces what it sent every 5 ms while a
    sample is unacknowledged, so a reader notices a lost fragment and NACKs it within a few
    milliseconds. One-off runs between two network namespaces at 2 % loss each way: 50 ms
    heartbeats took about 1.5x the clean link's epoch and 10 ms about 1.2x (semantic packets,
    25 epochs each); with 421 KB image tiles (50 epochs, two runs each, in turns) 10 ms with
    5 ms response delays gave lossy medians of 127 and 135 ms, and this profile 113 and
    115 ms. docs/bench/multihost.json holds the measured figures of this profile and of the
    3 s default. The cost, estimated from the RTPS layout and not measured: a heartbeat is
    about 100 bytes on the wire, so up to 20 KB/s per writer with unacknowledged data.
  * nackResponseDelay 0 and heartbeatResponseDelay 0 (defaults 5 ms each in 2.14): resend,
    and ask, as soon as a loss is seen. A lost fragment then costs one heartbeat period and
    a round trip, not that plus 10 ms of waiting.
  * Socket buffers of 4 MB: a burst of 16 tiles (or 16 packets) fits in the kernel's queues.
  The QoS depths that bound memory are the ROS ones (pathsc_ros/qos.py: KEEP_LAST 32 for
  packets and tiles, 1-2 for commands, maps and results).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pathsc_radio_udp</transport_id>
      <type>UDPv4</type>
      <maxMessageSize>1400</maxMessageSize>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pathsc_deployment_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pathsc_radio_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="pathsc_deployment_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>5000000</nanosec>
      </heartbeatPeriod>
      <nackResponseDelay>
        <sec>0</sec>
        <nanosec>0</nanosec>
      </nackResponseDelay>
    </times>
  </data_writer>
  <data_reader profile_name="pathsc_deployment_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay>
        <sec>0</sec>
        <nanosec>0</nanosec>
      </heartbeatResponseDelay>
    </times>
  </data_reader>
</profiles>
