"""A tour of romo's compiled kernels on small synthetic data.

    python examples/kernels_tour.py

Each step prints what it computed; shapes and units follow docs/conventions.md.
"""
import numpy as np

from romo import kernels

rng = np.random.default_rng(7)

# 1. Sinkhorn with dustbins: 5 points (one ghost) against 4 labels.
scores = np.full((1, 5, 4), -2.0, np.float32)
scores[0, [0, 1, 2, 3], [2, 0, 3, 1]] = 4.0  # point i matches label perm[i]; point 4 is a ghost
P = np.exp(kernels.sinkhorn_log(scores, dustbin=0.0, iters=100))[0]
print("labels per point:", np.where(P.argmax(1)[:5] == 4, -1, P.argmax(1)[:5]), "(-1: dustbin)")

# 2. k-NN and EdgeConv inputs over a padded batch of 2 frames.
pts = rng.normal(size=(2, 6, 3)).astype(np.float32)
idx, dist2 = kernels.knn_positions(pts, k=3, counts=[6, 4])
edges = kernels.edge_features(pts, idx, counts=[6, 4])
print("neighbours of point 0 in frame 1:", idx[1, 0], "edge features", edges.shape)

# 3. Tracklets: 3 markers drifting 1 cm per frame over 20 frames, shuffled per frame.
T = 20
track = np.array([[0.0, 0, 1], [0.3, 0, 1], [0, 0.3, 1.2]]) + np.arange(T)[:, None, None] * [0.01, 0, 0]
frames = [track[t][rng.permutation(3)] for t in range(T)]
points = np.concatenate(frames).astype(np.float32)
offsets = np.arange(T + 1) * 3
ids = kernels.build_tracklets(points, offsets, window=4, th_pos=0.06)
print("tracklets:", ids.max() + 1, "for 3 markers over", T, "frames")

# 4. FK and hybrid IK on a 4-joint chain.
parents = np.array([-1, 0, 1, 2])
offs = np.array([[0, 0, 1.0], [0, 0, 0.3], [0, 0, 0.3], [0, 0, 0.2]])
angles = rng.normal(0, 0.4, (10, 4))
local = kernels.twist_rotation(np.array([1.0, 0, 0]), np.stack([np.cos(angles), np.sin(angles)], -1))
_, joints = kernels.forward_kinematics(local, np.zeros((10, 3)), offs, parents)
twist = np.tile([1.0, 0.0], (10, 4, 1))
rot, trans = kernels.inverse_kinematics(joints, twist, offs, parents)
print("FK(IK(J)) error (m):", np.abs(kernels.forward_kinematics(rot, trans, offs, parents)[1] - joints).max())

# 5. Skinning: a marker 2 cm off the last bone follows it.
rest_rot = np.tile(np.eye(3), (1, 4, 1, 1))
_, rest = kernels.forward_kinematics(rest_rot, np.zeros((1, 3)), offs, parents)
G, X = kernels.forward_kinematics(rot, trans, offs, parents)
marker = rest[0, 3] + [0.02, 0, 0]
w = np.array([[0, 0, 0, 1.0]])
print("marker path, first 3 frames (m):\n", kernels.skin_markers(G, X, rest[0], marker[None], w)[:3, 0].round(3))
