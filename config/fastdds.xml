<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS defaults for every node of the cell (loopback.ros_env sets FASTRTPS_DEFAULT_PROFILES_FILE to this
     file unless it is set already). Fast DDS asks a reliable reader to acknowledge only with its periodic
     heartbeat, every 3 s by default, and the reader answers 5 ms later: a reliable sample not yet
     acknowledged died with its publisher (the last camera frames of a run, a killed policy's last marker),
     and waiting for the acknowledgement (wait_for_all_acked) took 2.9 s. Here it takes about 5 ms
     (tools/ack_latency.py measures both). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="tapnet_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>5000000</nanosec></heartbeatPeriod>
    </times>
  </publisher>
  <subscriber profile_name="tapnet_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
    </times>
  </subscriber>
</profiles>
