<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The FastDDS defaults of every node of the emulator (cnc_ros.process.init_node_process points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the environment names a file of its own).

  A reliable writer repairs a sample a reader lost only after its next heartbeat: FastDDS's default
  period is 3 s, and a lockstep tick, or the recorder's drain at the end of a run, then waits for it
  (cnc run's shutdown_s was 3.0-3.4 s in 4 of 4 runs here, 0.70-0.98 s with 50 ms). 100 ms keeps that
  wait short at the cost of a few hundred heartbeats a second on the local host.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="cnc_emulator_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
