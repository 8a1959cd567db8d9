# Obstacles of the default scene (hmp_ros.scene.loader), metres, in frame_id.
# Types: sphere (radius), box (size: full edge lengths), cylinder and capsule
# (radius, length, axis along local z). Orientation: rpy [roll, pitch, yaw]
# or quaternion [w, x, y, z]; default none.
frame_id: world
obstacles:
  - name: chair
    type: sphere
    center: [1.2, 0.6, 0.45]
    radius: 0.45
  - name: table
    type: box
    center: [2.5, -0.8, 0.375]
    size: [1.2, 0.8, 0.75]
    rpy: [0.0, 0.0, 0.3]
  - name: pillar
    type: cylinder
    center: [0.0, 2.0, 1.25]
    radius: 0.2
    length: 2.5
