"""cuvo: learned monocular visual odometry (CUVO) — SEA-RAFT flow, a TartanVO-style pose network with
context attention and uncertainty-selected local pose, analogy augmentation, and evaluation that agrees
with evo, the KITTI devkit and TartanVO's evaluator.

Conventions (DESIGN §2): OpenCV camera frame (x right, y down, z forward); `T_a_b` maps points from frame b
into frame a; trajectories hold `T_w_c` (camera-to-world) in float64; flow is (B,2,H,W) with u first.
"""

__version__ = "0.1.0"
