# An example trajectory for `vibration-shaping shape` (the joints of config/small_arm.yaml).
#
# As a MoveIt plan looks on its way to a joint_trajectory_controller: four waypoints joined by a
# spline in joint space, time-parameterised with a trapezoidal velocity along the path (at 95 %
# of the velocity and acceleration limits, the jerk not bounded), sampled every 0.1 s with
# positions, velocities and accelerations.
#
# Run:  vibration-shaping shape config/example_trajectory.yaml
joint_names: [shoulder_pan, shoulder_lift, elbow, wrist]
points:
- time_from_start: {sec: 0, nanosec: 0}
  positions: [0.0, 0.0, 0.0, 0.0]
  velocities: [0.0, 0.0, 0.0, 0.0]
  accelerations: [0.0, 0.0, 0.0, 0.0]
- time_from_start: {sec: 0, nanosec: 98529151}
  positions: [0.007895, -0.007968, 0.010993, 0.001476]
  velocities: [0.160247, -0.161719, 0.223116, 0.029967]
  accelerations: [1.626344, -1.64026, 2.263152, 0.304698]
- time_from_start: {sec: 0, nanosec: 197058302}
  positions: [0.031577, -0.031846, 0.043939, 0.005917]
  velocities: [0.32046, -0.322646, 0.445259, 0.060346]
  accelerations: [1.625506, -1.620153, 2.238438, 0.31517]
- time_from_start: {sec: 0, nanosec: 295587453}
  positions: [0.071038, -0.071399, 0.098551, 0.013445]
  velocities: [0.480476, -0.478818, 0.661557, 0.093202]
  accelerations: [1.621876, -1.533025, 2.131343, 0.360549]
- time_from_start: {sec: 0, nanosec: 394116605}
  positions: [0.126239, -0.125716, 0.173709, 0.024535]
  velocities: [0.639864, -0.619934, 0.859348, 0.133899]
  accelerations: [1.612102, -1.298449, 1.843011, 0.482724]
- time_from_start: {sec: 0, nanosec: 492645756}
  positions: [0.19679, -0.192165, 0.266132, 0.04035]
  velocities: [0.767103, -0.698467, 0.975533, 0.185215]
  accelerations: [-0.025779, 0.618699, -0.760484, 0.322239]
- time_from_start: {sec: 0, nanosec: 591174907}
  positions: [0.272231, -0.257596, 0.358085, 0.060364]
  velocities: [0.764074, -0.625767, 0.886172, 0.22308]
  accelerations: [-0.035709, 0.857006, -1.053403, 0.446357]
- time_from_start: {sec: 0, nanosec: 689704058}
  positions: [0.347325, -0.314707, 0.439812, 0.084711]
  velocities: [0.760066, -0.529587, 0.767951, 0.273173]
  accelerations: [-0.045638, 1.095313, -1.346323, 0.570476]
- time_from_start: {sec: 0, nanosec: 788233209}
  positions: [0.421976, -0.361184, 0.508469, 0.114597]
  velocities: [0.75508, -0.409927, 0.620868, 0.335496]
  accelerations: [-0.055568, 1.33362, -1.639242, 0.694594]
- time_from_start: {sec: 0, nanosec: 886762360}
  positions: [0.496088, -0.394715, 0.561211, 0.151225]
  velocities: [0.749116, -0.266786, 0.444925, 0.410049]
  accelerations: [-0.065497, 1.571928, -1.932161, 0.818712]
- time_from_start: {sec: 0, nanosec: 985291512}
  positions: [0.569563, -0.412986, 0.595197, 0.195802]
  velocities: [0.742174, -0.100165, 0.24012, 0.496831]
  accelerations: [-0.075426, 1.810235, -2.22508, 0.942831]
- time_from_start: {sec: 1, nanosec: 83820663}
  positions: [0.642307, -0.413682, 0.607581, 0.249532]
  velocities: [0.734253, 0.089936, 0.006454, 0.595841]
  accelerations: [-0.085356, 2.048542, -2.518, 1.066949]
- time_from_start: {sec: 1, nanosec: 182349814}
  positions: [0.71422, -0.3945, 0.59553, 0.313613]
  velocities: [0.725035, 0.302329, -0.254682, 0.706067]
  accelerations: [-0.127846, 2.165486, -2.668835, 1.087464]
- time_from_start: {sec: 1, nanosec: 280878965}
  positions: [0.784755, -0.354803, 0.558165, 0.387817]
  velocities: [0.703878, 0.497348, -0.49685, 0.793647]
  accelerations: [-0.301612, 1.793131, -2.246832, 0.690286]
- time_from_start: {sec: 1, nanosec: 379408116}
  positions: [0.852362, -0.297698, 0.498987, 0.468722]
  velocities: [0.6656, 0.65568, -0.697439, 0.842094]
  accelerations: [-0.475378, 1.420776, -1.82483, 0.293107]
- time_from_start: {sec: 1, nanosec: 477937267}
  positions: [0.915355, -0.226801, 0.422094, 0.552473]
  velocities: [0.6102, 0.777324, -0.856448, 0.851407]
  accelerations: [-0.649143, 1.048421, -1.402828, -0.104072]
- time_from_start: {sec: 1, nanosec: 576466419}
  positions: [0.972045, -0.145725, 0.331583, 0.635214]
  velocities: [0.53768, 0.86228, -0.973878, 0.821586]
  accelerations: [-0.822909, 0.676066, -0.980825, -0.501251]
- time_from_start: {sec: 1, nanosec: 674995570}
  positions: [1.020747, -0.058086, 0.231549, 0.713088]
  velocities: [0.448039, 0.910548, -1.049728, 0.752631]
  accelerations: [-0.996675, 0.30371, -0.558823, -0.898429]
- time_from_start: {sec: 1, nanosec: 773524721}
  positions: [1.059773, 0.032501, 0.126091, 0.78224]
  velocities: [0.341277, 0.922129, -1.083998, 0.644543]
  accelerations: [-1.170441, -0.068645, -0.13682, -1.295608]
- time_from_start: {sec: 1, nanosec: 872053872}
  positions: [1.087436, 0.122422, 0.019304, 0.838815]
  velocities: [0.217394, 0.897021, -1.076689, 0.497321]
  accelerations: [-1.344206, -0.441, 0.285182, -1.692787]
- time_from_start: {sec: 1, nanosec: 970583023}
  positions: [1.10205, 0.208062, -0.084714, 0.878956]
  velocities: [0.07639, 0.835226, -1.027801, 0.310965]
  accelerations: [-1.517972, -0.813355, 0.707184, -2.089966]
- time_from_start: {sec: 2, nanosec: 69112174}
  positions: [1.101927, 0.285805, -0.181867, 0.898808]
  velocities: [-0.081735, 0.736743, -0.937333, 0.085476]
  accelerations: [-1.691738, -1.18571, 1.129187, -2.487144]
- time_from_start: {sec: 2, nanosec: 167641326}
  positions: [1.085679, 0.35246, -0.268517, 0.895073]
  velocities: [-0.245675, 0.617589, -0.822715, -0.157949]
  accelerations: [-1.579085, -1.152305, 1.109627, -2.347288]
- time_from_start: {sec: 2, nanosec: 266170477}
  positions: [1.054105, 0.407934, -0.344401, 0.868558]
  velocities: [-0.392211, 0.510657, -0.719744, -0.375773]
  accelerations: [-1.395389, -1.018257, 0.980544, -2.074228]
- time_from_start: {sec: 2, nanosec: 364699628}
  positions: [1.008985, 0.453523, -0.410766, 0.821907]
  velocities: [-0.520648, 0.416933, -0.629491, -0.566692]
  accelerations: [-1.211694, -0.884209, 0.851461, -1.801167]
- time_from_start: {sec: 2, nanosec: 463228779}
  positions: [0.952101, 0.490528, -0.468865, 0.75777]
  velocities: [-0.630985, 0.336416, -0.551956, -0.730708]
  accelerations: [-1.027999, -0.750162, 0.722378, -1.528107]
- time_from_start: {sec: 2, nanosec: 561757930}
  positions: [0.885238, 0.52025, -0.519951, 0.678799]
  velocities: [-0.723223, 0.269107, -0.48714, -0.867819]
  accelerations: [-0.844304, -0.616114, 0.593295, -1.255046]
- time_from_start: {sec: 2, nanosec: 660287081}
  positions: [0.810178, 0.543991, -0.565278, 0.587643]
  velocities: [-0.797362, 0.215006, -0.435043, -0.978025]
  accelerations: [-0.660609, -0.482066, 0.464212, -0.981986]
- time_from_start: {sec: 2, nanosec: 758816233}
  positions: [0.728706, 0.563052, -0.606098, 0.486954]
  velocities: [-0.853402, 0.174112, -0.395664, -1.061327]
  accelerations: [-0.476914, -0.348018, 0.335128, -0.708926]
- time_from_start: {sec: 2, nanosec: 857345384}
  positions: [0.648553, 0.577752, -0.641194, 0.386843]
  velocities: [-0.739953, 0.123045, -0.308189, -0.927499]
  accelerations: [1.665888, -0.466622, 0.930673, 2.038807]
- time_from_start: {sec: 2, nanosec: 955874535}
  positions: [0.584088, 0.58787, -0.667291, 0.305882]
  velocities: [-0.565654, 0.084483, -0.22363, -0.711514]
  accelerations: [1.846707, -0.334673, 0.803611, 2.307591]
- time_from_start: {sec: 3, nanosec: 54403686}
  positions: [0.537459, 0.594672, -0.685524, 0.247188]
  velocities: [-0.37975, 0.054391, -0.147227, -0.478277]
  accelerations: [1.913868, -0.285664, 0.756417, 2.407425]
- time_from_start: {sec: 3, nanosec: 152932837}
  positions: [0.50937, 0.598672, -0.696385, 0.211804]
  velocities: [-0.19018, 0.026972, -0.073399, -0.239593]
  accelerations: [1.929367, -0.274354, 0.745526, 2.430464]
- time_from_start: {sec: 3, nanosec: 251461988}
  positions: [0.5, 0.6, -0.7, 0.2]
  velocities: [0.0, 0.0, 0.0, 0.0]
  accelerations: [0.0, 0.0, 0.0, 0.0]
