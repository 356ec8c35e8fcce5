<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profiles of the fourwia graph (rmw_fastrtps reads this file when
  FASTRTPS_DEFAULT_PROFILES_FILE names it; fourwia_ros.dds sets that for every fourwia process).

  Only one setting differs from Fast DDS's defaults: how often a reliable writer sends a
  HEARTBEAT while a reader has not acknowledged everything. A sample lost on the way (a shared
  memory port or UDP socket buffer full while the reading process is descheduled on a loaded
  machine) is resent only after the reader answers a HEARTBEAT, and until then a reliable reader
  delivers nothing newer from that writer (in order). With the default period of 3 s a consumer
  of a lockstep run saw the run's first 0.6 s and then nothing, and lost the rest when the writer
  exited first (issue 15: README "Events executor everywhere"). 50 ms bounds that stall.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="fourwia_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
