# noqa: A005  (imu_planar_odom.io is always imported by its full name)
"""
Input and output over arrays.

The phone-app CSV readers and the accelerometer-onto-gyroscope merge (``phone_csv``), the
``csv2bag()`` function (``convert``), the simulator's export writers (``phone_export``), rosbag2
bag writing and reading (``bag_writer``, ``bag_reader``, with the numpy Imu CDR codec
``imu_cdr``, ``imu_cdr_pack``), the serialised Path (``path_buffer``), the trajectory CSV,
bias files, and signals and staged output (``signals_and_staging``).

Nothing here imports rclpy: bags are written and read with rosbags, so the offline tools run
without a ROS install.
"""
