<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant discovery of the launcher's graph (ipc_bringup.graph.graph_env sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is set already).

  A participant announces itself to the others (SPDP) a few times at start-up, then every
  leaseAnnouncement period. With loopback-only discovery two node processes that missed
  each other's first announcements found each other only at the next periodic one, 3 s
  later by default: on this project's 2-core machines the disturbance node then missed every
  /clock of a short lockstep run (about 1 run in 4 of tests/graph/test_bag_mcap.py; none in
  32 with this profile). More start-up announcements and a 0.25 s period bound that delay.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="ipc_graph_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>50000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
