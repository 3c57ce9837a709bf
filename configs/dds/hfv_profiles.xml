<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS 2.9 profiles of hfv (docs/METHOD.md §Tick, §Safety, §Network). Loaded explicitly by common/dds before any participant
  is made; a participant is created from `hfv_participant`, entities from the named QoS classes below.

  Participant (hfv_participant): loopback only. Builtin transports off; one user transport: UDPv4 whitelisted
  to 127.0.0.1. No shared memory (neither the SHM transport nor data-sharing): see the participant. Discovery
  is unicast to 127.0.0.1 (no multicast locator is announced or listened on), with initial peers covering 32
  participant ids on this host. Participant lease shortened to 3 s (announced every 1 s) so that a dead process is noticed quickly (the default is 20 s).

  QoS classes, one set per clock mode (deadlines and leases are wall-clock):
    <mode>.sensor   streams sampled at a rate (joint state, image, wrench, features)
    <mode>.command  commands on the control path (directive, target pose, joint command)
    <mode>.state    latched state for late joiners (task state, landmark colours, spot targets): the writer keeps
                    the last sample (KEEP_LAST 1); readers keep 16, so that changes arriving together are not
                    overwritten before the listener takes them
    <mode>.status   per-tick status (control status, ik status, heartbeat, clock, ground truth)
  lockstep: every consumer must see every tick, in order: RELIABLE, KEEP_LAST 64 (sensor: 8), no deadlines (a
            stalled producer is caught by the sim's wall-clock tick timeout, docs/METHOD.md §Tick); the image alone is
            BEST_EFFORT over data-sharing (lockstep.image says why). The state writers send no heartbeat with
            their writes (disable_heartbeat_piggyback): Fast DDS adds one whenever the writer's history is full,
            which at KEEP_LAST 1 is every write, and every reader answers each; the periodic heartbeat (50 ms)
            still acknowledges and repairs. The other classes keep it: their history fills only when acknowledgements
            lag, and then that heartbeat is what repairs a loss quickly (at 50 % loss on the command path, the run
            took over 240 s without it; docs/PERFORMANCE.md).
  realtime: sensor BEST_EFFORT KEEP_LAST 1 with a deadline; commands RELIABLE KEEP_LAST 1 with a deadline and
            MANUAL_BY_TOPIC liveliness (docs/METHOD.md §Safety: AUTOMATIC liveliness waits for the participant lease).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>hfv_udp_loopback</transport_id>
        <type>UDPv4</type>
        <!-- initial peers on 127.0.0.1 are tried for participant ids 0..31 (default 4: too few for 6 services + tools) -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <!-- a 921 600-byte image is 15 datagrams of 64 KB: socket buffers for a few images, so that a burst is not
             dropped by the kernel and repaired by NACKs (capped by net.core.rmem_max / wmem_max) -->
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="hfv_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <!-- UDP on loopback only: no SHM transport, and data-sharing is OFF in every QoS class below but
               `image`. Fast DDS 2.9.1 locks its shared-memory mutexes with a timeout and throws when it expires
               ("owner died"), so a peer that is SIGSTOPped or killed while it holds one aborts the processes that
               talk to it (docs/FAULTS.md); data-sharing on the one 30 Hz image stream (one writer, hfv-sim) keeps
               that window small, and saves the 15 datagrams of every frame. -->
          <transport_id>hfv_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>3</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <participantID>-1</participantID>
      </rtps>
    </participant>

    <!-- ===================== lockstep ===================== -->
    <data_writer profile_name="lockstep.sensor">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <!-- a lost datagram is repaired within a heartbeat period (default 3 s) plus the response delays (5 ms
           each by default): lockstep waits on it, so keep them short; but 50 ms, not 5: every periodic
           heartbeat is answered by every reader, and at 5 ms (shorter than a tick at 10x) the heartbeats and their
           answers were half of the loop's datagrams (docs/PERFORMANCE.md) -->
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
        <nackResponseDelay><sec>0</sec><nanosec>500000</nanosec></nackResponseDelay>
      </times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>8</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="lockstep.sensor">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <times><heartbeatResponseDelay><sec>0</sec><nanosec>500000</nanosec></heartbeatResponseDelay></times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>8</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- the camera image (ECM/image_raw): BEST_EFFORT over data-sharing (the writer's pool in shared memory,
         for a reader on hfv-sim's host; a reader elsewhere gets it over UDP). Not RELIABLE: a reliable writer's
         event thread notifies every data-sharing reader at each periodic heartbeat, and a reader killed while
         it held its notification mutex leaves that mutex locked: the notification timed out, threw out of Fast
         DDS's event thread and aborted hfv-sim (fault_test kill -9 camera, 2 of 55 runs; docs/FAULTS.md). A
         best-effort writer notifies only when it writes, on the sim's thread, where dds::Writer catches the
         exception. Through shared memory nothing is lost; over UDP (a camera on another host) a lost frame
         stalls its tick until the sim's wall timeout, and the watchdog holds the arm. -->
    <data_writer profile_name="lockstep.image">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>AUTOMATIC</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>8</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="lockstep.image">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>AUTOMATIC</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>8</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <data_writer profile_name="lockstep.command">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <!-- a lost datagram is repaired within a heartbeat period (default 3 s) plus the response delays (5 ms
           each by default): lockstep waits on it, so keep them short; but 50 ms, not 5: every periodic
           heartbeat is answered by every reader, and at 5 ms (shorter than a tick at 10x) the heartbeats and their
           answers were half of the loop's datagrams (docs/PERFORMANCE.md) -->
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
        <nackResponseDelay><sec>0</sec><nanosec>500000</nanosec></nackResponseDelay>
      </times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos></topic>
    </data_writer>
    <data_reader profile_name="lockstep.command">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <times><heartbeatResponseDelay><sec>0</sec><nanosec>500000</nanosec></heartbeatResponseDelay></times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos></topic>
    </data_reader>
    <data_writer profile_name="lockstep.state">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <!-- no heartbeat with each write (see the header) -->
        <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <!-- a lost datagram is repaired within a heartbeat period (default 3 s) plus the response delays (5 ms
           each by default): lockstep waits on it, so keep them short; but 50 ms, not 5: every periodic
           heartbeat is answered by every reader, and at 5 ms (shorter than a tick at 10x) the heartbeats and their
           answers were half of the loop's datagrams (docs/PERFORMANCE.md) -->
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
        <nackResponseDelay><sec>0</sec><nanosec>500000</nanosec></nackResponseDelay>
      </times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
    </data_writer>
    <data_reader profile_name="lockstep.state">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <times><heartbeatResponseDelay><sec>0</sec><nanosec>500000</nanosec></heartbeatResponseDelay></times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>16</depth></historyQos></topic>
    </data_reader>
    <data_writer profile_name="lockstep.status">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <!-- a lost datagram is repaired within a heartbeat period (default 3 s) plus the response delays (5 ms
           each by default): lockstep waits on it, so keep them short; but 50 ms, not 5: every periodic
           heartbeat is answered by every reader, and at 5 ms (shorter than a tick at 10x) the heartbeats and their
           answers were half of the loop's datagrams (docs/PERFORMANCE.md) -->
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
        <nackResponseDelay><sec>0</sec><nanosec>500000</nanosec></nackResponseDelay>
      </times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos></topic>
    </data_writer>
    <data_reader profile_name="lockstep.status">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <times><heartbeatResponseDelay><sec>0</sec><nanosec>500000</nanosec></heartbeatResponseDelay></times>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos></topic>
    </data_reader>

    <!-- ===================== realtime ===================== -->
    <!-- sensor streams: newest value wins; deadline 100 ms = 3 camera periods (the 1 kHz streams are batched per tick) -->
    <data_writer profile_name="realtime.sensor">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <deadline><period><sec>0</sec><nanosec>100000000</nanosec></period></deadline>
        <liveliness><kind>MANUAL_BY_TOPIC</kind><lease_duration><sec>0</sec><nanosec>300000000</nanosec></lease_duration></liveliness>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="realtime.sensor">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <deadline><period><sec>0</sec><nanosec>100000000</nanosec></period></deadline>
        <liveliness><kind>MANUAL_BY_TOPIC</kind><lease_duration><sec>0</sec><nanosec>300000000</nanosec></lease_duration></liveliness>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- the camera image: the realtime sensor class, with data-sharing (see lockstep.image) -->
    <data_writer profile_name="realtime.image">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <deadline><period><sec>0</sec><nanosec>100000000</nanosec></period></deadline>
        <liveliness><kind>MANUAL_BY_TOPIC</kind><lease_duration><sec>0</sec><nanosec>300000000</nanosec></lease_duration></liveliness>
        <data_sharing><kind>AUTOMATIC</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="realtime.image">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <deadline><period><sec>0</sec><nanosec>100000000</nanosec></period></deadline>
        <liveliness><kind>MANUAL_BY_TOPIC</kind><lease_duration><sec>0</sec><nanosec>300000000</nanosec></lease_duration></liveliness>
        <data_sharing><kind>AUTOMATIC</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- commands: reliable, newest wins; deadline 100 ms (the sim's watchdog bound), liveliness lease 300 ms -->
    <data_writer profile_name="realtime.command">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <deadline><period><sec>0</sec><nanosec>100000000</nanosec></period></deadline>
        <liveliness><kind>MANUAL_BY_TOPIC</kind><lease_duration><sec>0</sec><nanosec>300000000</nanosec></lease_duration></liveliness>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
    </data_writer>
    <data_reader profile_name="realtime.command">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <deadline><period><sec>0</sec><nanosec>100000000</nanosec></period></deadline>
        <liveliness><kind>MANUAL_BY_TOPIC</kind><lease_duration><sec>0</sec><nanosec>300000000</nanosec></lease_duration></liveliness>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
    </data_reader>
    <data_writer profile_name="realtime.state">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
    </data_writer>
    <data_reader profile_name="realtime.state">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>16</depth></historyQos></topic>
    </data_reader>
    <data_writer profile_name="realtime.status">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos></topic>
    </data_writer>
    <data_reader profile_name="realtime.status">
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos></topic>
    </data_reader>
  </profiles>
</dds>
