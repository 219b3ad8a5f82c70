<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile for camera images between processes on one machine (a camera
     driver or the simulator in one process, the semantic_vtr nodes in another): the default
     shared-memory segment (512 KB) is smaller than a 640x360 bgr8 image (691 KB), so such an
     image goes over UDP in fragments, and with Linux's default socket buffers a best-effort
     image is then lost whole (about half at 10 Hz, all at 2 Hz, measured here). A 16 MB segment
     carries it in shared memory; UDP stays for discovery and other hosts.
     Use: export FASTRTPS_DEFAULT_PROFILES_FILE=<share/semantic_vtr>/config/fastdds_large_data.xml
     in every process of the graph (bench repeat --graph --rtf sets it for its own). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_large</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="semantic_vtr_large_data" is_default_profile="true">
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
