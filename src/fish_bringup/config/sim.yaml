/**:
  ros__parameters:
    real_time_factor: 1.0
    publish_rate: 50.0
