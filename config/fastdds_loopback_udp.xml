<?xml version="1.0" encoding="UTF-8" ?>
<!--
  fsp_ros: Fast DDS profile for a system whose processes all run on one host and must pick up a
  node restarted after a crash within a second.

  Use it for every process of the system (the fsp nodes and the tools talking to them):
    export FASTRTPS_DEFAULT_PROFILES_FILE=<install>/share/fsp_ros/config/fastdds_loopback_udp.xml
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT   # LOCALHOST would add shared memory back

  - UDP on 127.0.0.1 only, no multicast, no shared-memory transport. With shared memory, a process
    restarted after SIGKILL recreates the killed one's memory segment under the same name, and its
    peers keep writing into the old, unlinked one until Fast DDS's port watchdog notices (1-4 s).
  - Participants announce themselves every 0.25 s and are dropped 2 s after their last
    announcement, so a restarted process learns its peers at once.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>fsp_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="fsp_loopback_udp" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>fsp_loopback_udp</transport_id>
      </userTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
        <discovery_config>
          <leaseDuration><sec>2</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
