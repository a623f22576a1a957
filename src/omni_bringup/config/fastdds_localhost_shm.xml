<?xml version="1.0" encoding="UTF-8"?>
<!-- Development/test profile: large shared-memory segment, UDP confined to loopback.
     The default 512 KiB SHM segment cannot hold a 1.9 MB image, so Fast DDS falls back to
     fragmented UDP and a best-effort 30 Hz stream loses about a third of its frames.
     Load with FASTRTPS_DEFAULT_PROFILES_FILE=<this file> AND
     ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, so the middleware keeps these transports:
     with LOCALHOST, rmw_fastrtps adds its own settings and every participant again binds UDP
     on 0.0.0.0 and on the external address. With this profile every socket is on 127.0.0.1
     (unicast) or the discovery multicast group, and discovery still spans processes
     (shared memory + loopback UDP). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_large</transport_id>
        <type>SHM</type>
        <segment_size>33554432</segment_size>
        <maxMessageSize>8388608</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="omni_large_shm" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>shm_large</transport_id>
          <transport_id>udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
