rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    imu_planar_odom.source_format: simulated
    imu_planar_odom.sources: simulate wheel
    imu_planar_odom.time_base: samples are on the gyroscope's stamps, the 
      accelerometer linearly interpolated onto them and only the overlap of both
      kept (heading is integrated from the gyroscope, so its samples stay 
      unaltered); simulated phone clocks (simulate wheel).
  duration:
    nanoseconds: 20570000000
  files:
  - duration:
      nanoseconds: 20570000000
    message_count: 2058
    path: wheel.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000010400000
  message_count: 2058
  relative_file_paths:
  - wheel.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000010400000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 2058
    topic_metadata:
      name: /imu
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  version: 9
