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
  FastDDS keeps at most max_samples samples in a reader's or writer's history, 5000 by default, whatever
  depth the QoS asks for: a reader of /cnc/reference (depth 30 000: cnc_ros.contract) that had not yet
  taken the interpolator's first burst of 10 000 ticks lost ticks 5000 on for good, and the composed
  graph stalled at tick 5000. The limit is raised to the contract's deepest history; the samples are
  allocated as they come, not up front.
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
      <topic>
        <resourceLimitsQos>
          <max_samples>30000</max_samples>
        </resourceLimitsQos>
      </topic>
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
    <data_reader profile_name="cnc_emulator_reader" is_default_profile="true">
      <topic>
        <resourceLimitsQos>
          <max_samples>30000</max_samples>
        </resourceLimitsQos>
      </topic>
    </data_reader>
  </profiles>
</dds>
