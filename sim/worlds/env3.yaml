format: maslam-world/1
name: env3
description: dense obstacles and intricate passages
generator: {function: maslam.sim.generator.generate_office, seed: 3, flavour: dense, target_area_m2: 460.0,
  iteration: 1}
resolution: 0.1
robot_radius_m: 0.25
wall_thickness_m: 0.2
start: [17.85, 5.25, 0.0]
walls:
- [0.0, 0.0, 24.7, 0.0]
- [0.0, 20.6, 24.7, 20.6]
- [0.0, 0.0, 0.0, 20.6]
- [24.7, 0.0, 24.7, 20.6]
- [11.0, 0.0, 11.0, 8.7]
- [11.0, 9.7, 11.0, 13.3]
- [11.0, 14.5, 11.0, 20.6]
- [0.0, 10.7, 11.0, 10.7]
- [11.0, 10.5, 14.6, 10.5]
- [15.6, 10.5, 24.7, 10.5]
obstacles:
- type: box
  center: [4.55, 9.2]
  size: [3.5, 0.2]
- type: box
  center: [2.3, 5.45]
  size: [0.6, 0.9]
- type: box
  center: [8.25, 3.95]
  size: [0.7, 0.7]
- type: box
  center: [2.25, 1.6]
  size: [1.5, 1.0]
- type: box
  center: [5.0, 1.8]
  size: [0.6, 1.4]
- type: box
  center: [9.15, 6.25]
  size: [0.5, 0.7]
- type: box
  center: [8.5, 17.45]
  size: [0.2, 3.1]
- type: box
  center: [4.7, 13.25]
  size: [1.0, 0.9]
- type: box
  center: [6.35, 15.9]
  size: [0.9, 0.6]
- type: box
  center: [2.65, 14.15]
  size: [0.5, 1.1]
- type: box
  center: [1.6, 19.0]
  size: [0.6, 0.4]
- type: box
  center: [4.55, 16.35]
  size: [0.5, 1.7]
- type: box
  center: [9.65, 14.2]
  size: [0.5, 0.6]
- type: box
  center: [6.3, 13.45]
  size: [0.4, 0.7]
- type: box
  center: [5.8, 19.3]
  size: [0.6, 0.8]
- type: box
  center: [2.65, 12.0]
  size: [0.9, 0.4]
- type: box
  center: [14.3, 3.2]
  size: [3.0, 0.2]
- type: box
  center: [16.3, 8.7]
  size: [3.4, 0.2]
- type: box
  center: [17.25, 2.6]
  size: [0.5, 0.8]
- type: box
  center: [21.25, 6.2]
  size: [0.5, 1.2]
- type: box
  center: [19.75, 8.95]
  size: [0.5, 0.9]
- type: box
  center: [22.9, 8.05]
  size: [0.8, 0.7]
- type: box
  center: [19.2, 2.2]
  size: [1.6, 0.4]
- type: box
  center: [13.25, 7.1]
  size: [0.7, 0.8]
- type: box
  center: [14.7, 5.25]
  size: [0.6, 0.7]
- type: box
  center: [15.0, 1.35]
  size: [1.6, 0.5]
- type: box
  center: [12.15, 1.3]
  size: [0.5, 0.6]
- type: box
  center: [19.65, 6.85]
  size: [0.7, 1.7]
- type: box
  center: [21.0, 16.8]
  size: [3.8, 0.2]
- type: box
  center: [18.7, 14.1]
  size: [0.2, 3.2]
- type: box
  center: [20.5, 14.9]
  size: [0.8, 0.8]
- type: box
  center: [22.55, 12.8]
  size: [0.9, 1.0]
- type: box
  center: [12.5, 13.05]
  size: [0.4, 1.3]
- type: box
  center: [15.95, 18.55]
  size: [0.5, 1.3]
- type: box
  center: [23.4, 18.85]
  size: [0.6, 0.5]
- type: box
  center: [20.9, 12.25]
  size: [0.8, 0.7]
- type: box
  center: [23.0, 15.55]
  size: [0.6, 0.7]
- type: box
  center: [16.05, 14.1]
  size: [0.7, 0.6]
- type: circle
  center: [6.5, 3.3]
  radius: 0.3
- type: circle
  center: [8.9, 1.9]
  radius: 0.3
- type: circle
  center: [4.0, 6.2]
  radius: 0.3
- type: circle
  center: [9.8, 4.4]
  radius: 0.2
- type: circle
  center: [1.6, 3.2]
  radius: 0.2
- type: circle
  center: [7.9, 8.1]
  radius: 0.3
- type: circle
  center: [9.2, 7.9]
  radius: 0.2
- type: circle
  center: [6.7, 5.3]
  radius: 0.2
- type: circle
  center: [1.5, 8.1]
  radius: 0.2
- type: circle
  center: [5.7, 7.0]
  radius: 0.3
- type: circle
  center: [2.6, 15.7]
  radius: 0.2
- type: circle
  center: [3.4, 18.8]
  radius: 0.3
- type: circle
  center: [6.5, 17.6]
  radius: 0.2
- type: circle
  center: [8.2, 12.1]
  radius: 0.3
- type: circle
  center: [8.4, 14.5]
  radius: 0.2
- type: circle
  center: [2.3, 17.3]
  radius: 0.3
- type: circle
  center: [6.7, 11.9]
  radius: 0.2
- type: circle
  center: [9.9, 18.5]
  radius: 0.2
- type: circle
  center: [22.6, 1.7]
  radius: 0.3
- type: circle
  center: [12.1, 4.4]
  radius: 0.2
- type: circle
  center: [21.4, 4.6]
  radius: 0.2
- type: circle
  center: [16.0, 7.1]
  radius: 0.2
- type: circle
  center: [16.0, 5.3]
  radius: 0.2
- type: circle
  center: [23.0, 5.5]
  radius: 0.2
- type: circle
  center: [17.3, 7.5]
  radius: 0.3
- type: circle
  center: [22.9, 4.2]
  radius: 0.2
- type: circle
  center: [23.1, 6.7]
  radius: 0.2
- type: circle
  center: [21.5, 9.0]
  radius: 0.2
- type: circle
  center: [13.8, 16.5]
  radius: 0.3
- type: circle
  center: [14.6, 13.4]
  radius: 0.2
- type: circle
  center: [18.0, 18.3]
  radius: 0.2
- type: circle
  center: [15.9, 11.9]
  radius: 0.2
- type: circle
  center: [12.3, 16.0]
  radius: 0.2
- type: circle
  center: [18.0, 16.9]
  radius: 0.2
- type: circle
  center: [12.9, 18.0]
  radius: 0.2
- type: circle
  center: [14.6, 17.8]
  radius: 0.2
