/**:
  ros__parameters:
    real_time_factor: 1.0
    publish_rate: 50.0
    # the virtual overhead camera (the tracker's default calibration: the image is the tank)
    camera_rate: 30.0
    camera_width: 640
    camera_height: 480
