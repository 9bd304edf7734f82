<?xml version="1.0" encoding="UTF-8" ?>
<!--
  fsp_ros: Fast DDS profile for a system split over two (or a few) hosts, e.g. the controller and
  the simulator or real plant on one computer, the estimator, the monitor and RViz on another.

  Use it for every process on every host (the fsp nodes and the tools talking to them), with the
  same ROS_DOMAIN_ID everywhere and the other host's address as a static peer:
    export FASTRTPS_DEFAULT_PROFILES_FILE=<install>/share/fsp_ros/config/fastdds_two_hosts.xml
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET   # LOCALHOST would keep each host to itself
    export ROS_STATIC_PEERS=192.168.1.20          # the other host (';' between several)

  - UDP on every interface, no shared-memory transport: processes on one host talk as they do to
    the other host, and a process restarted after SIGKILL is reached at once (with shared memory
    its peers keep writing into the killed process's segment for 1-4 s).
  - Multicast discovery stays on where the network carries it; the static peers find the other
    host where it does not. A static peer without a port is tried on the discovery ports of its
    first 32 participants (Fast DDS's default is 4, too few for the nodes plus RViz and the CLI).
  - Participants announce themselves every 0.25 s, so a restarted process learns its peers at
    once, and are dropped only 20 s (Fast DDS's default) after their last announcement: a link
    that is down for a few seconds keeps every match.
  - Reliable writers send a heartbeat every 0.1 s (Fast DDS's default is 3 s). A reliable reader
    hands samples over in order: after a link outage it holds the new ones until the writer's
    next heartbeat lets it repair or skip the gap, so with the default a reliable topic
    (leg_lengths and pzt_voltage to the monitor) stays silent up to 3 s after the link is back.
  - Start every process once the network is up: Fast DDS lists the interfaces when a participant
    is created and leaves out those not running yet; a process started before announces
    127.0.0.1 only, and the other host never reaches it until it is restarted.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>fsp_hosts_udp</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="fsp_two_hosts" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>fsp_hosts_udp</transport_id>
      </userTransports>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>20</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="fsp_two_hosts_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
