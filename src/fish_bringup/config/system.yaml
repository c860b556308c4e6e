# The fish as processes, for `fish up` (fish_bringup/orchestrator.py).
#   namespace: where every node lives
#   nodes:     started with either backend; `params` is a ROS parameter file (relative paths
#              are relative to this file)
#   backends:  what --backend sim|hardware adds: the only difference between the two
namespace: /fish
nodes:
  cpg: {params: cpg.yaml}
  tracker: {params: tracker.yaml}
  pilot: {params: pilot.yaml}
backends:
  sim:
    sim: {params: sim.yaml}
    # the virtual overhead camera, drawing the fish of the sim's odom (--without sim_camera:
    # no camera frames)
    sim_camera: {params: sim_camera.yaml}
  hardware:
    servo_driver: {params: servo_driver.yaml}
