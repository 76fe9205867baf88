"""Channel names of the paper's sensor stack (Xsens suit through inverse kinematics, iFeel shoes).

The order is the one of the logs written by the paper's pipeline: 66 joint angles, 66 joint
velocities in the same joint order, then the left and right shoe wrenches.
"""

#: The 66 joint axes of the human model, in log order (``j<Joint>_rot<x|y|z>``).
JOINTS = (
    "jL5S1_rotx", "jRightHip_rotx", "jLeftHip_rotx", "jLeftHip_roty", "jLeftHip_rotz",
    "jLeftKnee_rotx", "jLeftKnee_roty", "jLeftKnee_rotz", "jLeftAnkle_rotx", "jLeftAnkle_roty",
    "jLeftAnkle_rotz", "jLeftBallFoot_rotx", "jLeftBallFoot_roty", "jLeftBallFoot_rotz",
    "jRightHip_roty", "jRightHip_rotz", "jRightKnee_rotx", "jRightKnee_roty", "jRightKnee_rotz",
    "jRightAnkle_rotx", "jRightAnkle_roty", "jRightAnkle_rotz", "jRightBallFoot_rotx",
    "jRightBallFoot_roty", "jRightBallFoot_rotz", "jL5S1_roty", "jL5S1_rotz", "jL4L3_rotx",
    "jL4L3_roty", "jL4L3_rotz", "jL1T12_rotx", "jL1T12_roty", "jL1T12_rotz", "jT9T8_rotx",
    "jT9T8_roty", "jT9T8_rotz", "jLeftC7Shoulder_rotx", "jT1C7_rotx", "jRightC7Shoulder_rotx",
    "jRightC7Shoulder_roty", "jRightC7Shoulder_rotz", "jRightShoulder_rotx", "jRightShoulder_roty",
    "jRightShoulder_rotz", "jRightElbow_rotx", "jRightElbow_roty", "jRightElbow_rotz",
    "jRightWrist_rotx", "jRightWrist_roty", "jRightWrist_rotz", "jT1C7_roty", "jT1C7_rotz",
    "jC1Head_rotx", "jC1Head_roty", "jC1Head_rotz", "jLeftC7Shoulder_roty", "jLeftC7Shoulder_rotz",
    "jLeftShoulder_rotx", "jLeftShoulder_roty", "jLeftShoulder_rotz", "jLeftElbow_rotx",
    "jLeftElbow_roty", "jLeftElbow_rotz", "jLeftWrist_rotx", "jLeftWrist_roty", "jLeftWrist_rotz",
)

#: Joint angle channels (rad).
ANGLES = tuple(f"{joint}_val" for joint in JOINTS)

#: Joint velocity channels (rad/s).
VELOCITIES = tuple(f"{joint}_vel" for joint in JOINTS)

#: Ground wrench channels of the sensorized shoes: forces (N), then torques (N m), left then right.
WRENCHES = tuple(f"{side}_shoe_{axis}" for side in ("l", "r") for axis in ("fx", "fy", "fz", "tx", "ty", "tz"))

#: All 144 channels in log order.
CHANNELS = ANGLES + VELOCITIES + WRENCHES

#: The forecast channels of the paper's experiment: the 66 joint angles and the 12 shoe wrenches.
PAPER_TARGETS = ANGLES + WRENCHES

# Named channels for plots and checks. Sign conventions were read off the paper's lifting logs
# (squats and stoops): the knee flexes about its y axis, and flexion is positive (about 0 deg with the
# leg straight, 20 to 70 deg when squatting). The shoes report the ground reaction force on the foot,
# so the vertical force is positive while the foot carries weight (both feet sum to about body weight).

#: Right knee flexion angle (rad), positive = flexion.
RIGHT_KNEE_FLEXION = "jRightKnee_roty_val"

#: Left knee flexion angle (rad), positive = flexion.
LEFT_KNEE_FLEXION = "jLeftKnee_roty_val"

#: Vertical ground reaction force under the left shoe (N), positive = loaded.
LEFT_SHOE_VERTICAL_FORCE = "l_shoe_fz"

#: Vertical ground reaction force under the right shoe (N), positive = loaded.
RIGHT_SHOE_VERTICAL_FORCE = "r_shoe_fz"


def channel_groups(names):
    """Positions of the channels of each kind among ``names``: ``{"angles", "velocities",
    "forces", "torques", "other"}`` (joint angles ``*_val``, joint velocities ``*_vel``, shoe
    forces ``*_shoe_f*``, shoe torques ``*_shoe_t*``, everything else), the kinds that are absent
    left out.

    Examples
    --------
    >>> channel_groups(["jL5S1_rotx_val", "l_shoe_fz", "jL5S1_rotx_vel", "l_shoe_tx", "time"])
    {'angles': [0], 'velocities': [2], 'forces': [1], 'torques': [3], 'other': [4]}
    """
    def kind(name):
        name = str(name)
        if name.endswith("_val"):
            return "angles"
        if name.endswith("_vel"):
            return "velocities"
        if "_shoe_f" in name:
            return "forces"
        if "_shoe_t" in name:
            return "torques"
        return "other"

    groups = {}
    for i, name in enumerate(names):
        groups.setdefault(kind(name), []).append(i)
    order = ("angles", "velocities", "forces", "torques", "other")
    return {group: groups[group] for group in order if group in groups}
