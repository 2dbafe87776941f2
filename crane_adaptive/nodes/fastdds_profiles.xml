<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of the crane_adaptive executables (runtime.apply_network_defaults sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the environment names another one).

  A reliable reader acknowledges a sample when the writer's next heartbeat comes. Fast DDS's
  default heartbeat period is 3 s, so the acknowledgement of the last command a controller sends
  before it exits (the safe command) took up to 2.5 s; with 50 ms it takes about 30 ms, and the
  controller can wait for it (Publisher.wait_for_all_acked) within its 0.5 s bound. QoS
  policies stay ROS's: only the heartbeat period is set here.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <publisher profile_name="crane_adaptive_publisher" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeatPeriod>
      </times>
    </publisher>
  </profiles>
</dds>
