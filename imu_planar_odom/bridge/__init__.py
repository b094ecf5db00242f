"""
The phone bridge without ROS: phone samples from the network to Imu samples on the ROS clock.

- :mod:`.push_server`, :mod:`.ordering`, :mod:`.sensorlogger_push`: Sensor Logger's HTTP Push
  (the server, the batches back in order, the batches parsed).
- :mod:`.phyphox_poller`, :mod:`.phyphox_protocol`, :mod:`.phyphox_timebase`: phyphox's remote
  access (the client, the answers parsed, experiment time to UTC).
- :mod:`.clock`, :mod:`.pipeline`: the phone clock mapped to the ROS clock, the two sensors
  merged and handed on in stamp order.
- :mod:`.json_text`: JSON decoding with error messages that name the offending value.

The ``phone_bridge`` node (:mod:`imu_planar_odom.ros.bridge_node`) runs them and publishes.
"""
