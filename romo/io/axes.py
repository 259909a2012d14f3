"""The one axis change romo makes: Y-up files to romo's Z up."""
import numpy as np

# (x, y, z) -> (x, -z, y): a +90 degree turn about X, taking +Y (up in the file) to +Z
# and +Z (the file's forward) to -Y (romo's forward).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def y_up_points_to_z_up(p: np.ndarray) -> np.ndarray:
    """(..., 3) positions or directions in a Y-up frame -> the same in romo's Z-up frame."""
    return np.asarray(p) @ Y_UP_TO_Z_UP.T


def y_up_rotations_to_z_up(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations expressed in a Y-up frame -> the same rotations in the Z-up frame (C R C^T)."""
    C = Y_UP_TO_Z_UP
    return C @ np.asarray(R) @ C.T
