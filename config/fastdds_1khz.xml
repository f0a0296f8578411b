<?xml version="1.0" encoding="UTF-8"?>
<!--
  Opt-in Fast DDS profile for twins at 1 kHz (rmw_fastrtps_cpp, Fast DDS 2.14 / ROS 2 Jazzy):

      export FASTRTPS_DEFAULT_PROFILES_FILE=/path/to/config/fastdds_1khz.xml

  before any node starts (Fast DDS reads it once, at the first participant). Other RMWs
  ignore it.

  What it changes: only the timing of reliable writers. Each reliable write otherwise
  restarts the writer's 0 ms NACK-suppression timer of every matched reader, and that wakes
  Fast DDS's event thread once per message (3,100 wake-ups/s for the plant at 1 kHz). With
  10 ms, a NACK that arrives within 10 ms of a sample is ignored: a lost sample is resent
  at most 10 ms later instead of at once. On one host, over shared memory, nothing is lost.

  What it keeps: reliability, durability, history and depth of every topic stay the ones
  the nodes ask for (rmw_fastrtps sets them from the ROS QoS on top of this profile, and
  this profile sets no <qos> and no <topic>, which could raise a depth). No participant
  profile either: transports and discovery (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) stay
  rmw_fastrtps's own. docs/interface.md, "Fast DDS profile for 1 kHz", has the numbers.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="llrr_1khz_writer" is_default_profile="true">
      <times>
        <nackSupressionDuration>
          <sec>0</sec>
          <nanosec>10000000</nanosec>
        </nackSupressionDuration>
      </times>
    </data_writer>
  </profiles>
</dds>
