# fish-camera under `fish up --backend hardware --camera SOURCE` (the source comes from
# --camera; override any of these with --set camera.NAME=VALUE)
/**:
  ros__parameters:
    encoding: rgb8
    # width: 1280
    # height: 720
    # fps: 30.0
    # camera_info_file: /path/to/camera.yaml   (fish calibrate camera)
