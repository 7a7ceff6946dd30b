<?xml version="1.0" encoding="UTF-8"?>
<!--
  FastDDS profile of qdp: loopback only, large shared-memory segments.
  Loaded through FASTRTPS_DEFAULT_PROFILES_FILE (set by qdp_common.dds.ensure_localhost_dds and
  scripts/test.sh). This machine has no network but loopback: FastDDS's builtin transports would send
  discovery multicast out of every interface, so they are off and UDP is whitelisted to 127.0.0.1.
  The 32 MiB SHM segment (default 512 KB) keeps 1280x720 images at 30 Hz fast (see RECIPES.md).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>qdp_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>qdp_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="qdp_localhost_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>qdp_shm</transport_id>
        <transport_id>qdp_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
