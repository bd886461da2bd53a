<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The FastDDS defaults of every node of the emulator (cnc_ros.process.init_node_process points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the environment names a file of its own).

  A reliable writer repairs a sample a reader lost only after its next heartbeat: FastDDS's default
  period is 3 s, and a lockstep tick, or the recorder's drain at the end of a run, then waits for it
  (cnc run's shutdown_s was 3.0-3.4 s in 4 of 4 runs here, 0.70-0.98 s with 50 ms). 100 ms keeps that
  wait short at the cost of a few hundred heartbeats a second on the local host.

  A participant announces itself 5 times, 100 ms apart, and then every 3 s. The nodes of a run start
  one after another over 1-3 s (each imports numpy and rclpy first): two that missed each other's first
  announcements match only at the next 3 s one, and the plant's first tick waits for every match.
  30 announcements 100 ms apart cover the whole start-up of a graph.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="cnc_emulator_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>30</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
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
