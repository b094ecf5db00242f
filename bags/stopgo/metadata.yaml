rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    imu_planar_odom.source_format: simulated
    imu_planar_odom.sources: simulate stopgo
    imu_planar_odom.time_base: samples are on the gyroscope's stamps, the 
      accelerometer linearly interpolated onto them and only the overlap of both
      kept (heading is integrated from the gyroscope, so its samples stay 
      unaltered); simulated phone clocks (simulate stopgo).
  duration:
    nanoseconds: 29980000000
  files:
  - duration:
      nanoseconds: 29980000000
    message_count: 2999
    path: stopgo.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000000010400000
  message_count: 2999
  relative_file_paths:
  - stopgo.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000000010400000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 2999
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
