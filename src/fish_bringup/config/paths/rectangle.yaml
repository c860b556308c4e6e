# A 1.6 x 0.8 m rectangle centred in the prototype's 3 x 2 m tank (m, frame `tank`), swum
# counter-clockwise: fish pilot path src/fish_bringup/config/paths/rectangle.yaml --loop
waypoints: [[0.7, 0.6], [2.3, 0.6], [2.3, 1.4], [0.7, 1.4]]
loop: true
