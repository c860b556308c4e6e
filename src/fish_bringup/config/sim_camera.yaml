# the virtual overhead camera (the tracker's default calibration: the image is the tank)
/**:
  ros__parameters:
    camera_rate: 30.0
    camera_width: 640
    camera_height: 480
