<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for nonplanar-safety graphs on one machine (tests, demo, PyPI setup).
  Select it with FASTRTPS_DEFAULT_PROFILES_FILE (make, the tests and nonplanar-launch do).
  * Shared-memory segments of 16 MiB instead of 512 KiB: a road patch (0.3-0.7 MB) no longer
    overflows the segment, which made Fast DDS drop the small messages queued behind it
    (0.2-3 % of odom/imu lost at the demo rate, for every subscriber, not only the recorder).
  * UDP only on loopback, and a writer heartbeat of 50 ms instead of 3 s, so that a reliable
    writer repairs a lost sample within one control period instead of seconds.
  * Participant announcements every 0.5 s instead of 3 s: a participant that missed another's
    initial announcements (started while the other was still importing) otherwise discovered it
    only 3-4 s later (bench_graph.py: a monitor process started first matched 3.1-3.7 s late in
    most runs; with announcements every 0.5 s within 0.05-0.73 s in all of about 20). In the lockstep
    graph a link matched that late (road_map -> safety, say) probably left the planner without inputs
    while the simulation already runs: 2 of about 27 runs lost the car in the U-turn before this change,
    0 of 15 after.
  * The first second of a participant's life: 20 announcements every 50 ms (default 5 every 100 ms), so that
    the participants already running discover a new one at once, not at their next 0.5 s announcement. The
    discovery of a link is two-sided (the reader learns of the writer, the writer of the reader); with one
    side up to 0.5 s late, the composed graph (nonplanar-launch compose) sometimes started stepping before
    the planner's correction reached the EBD: 1.9 s of sim time without a correction in one bench run.
  Across machines or containers use fastdds_network.xml.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>4096</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="nonplanar_large_shm" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large</transport_id>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="nonplanar_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
