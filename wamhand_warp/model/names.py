"""The one definition of the names and indices of fingers, pads, axes and wrench components.

Every array with a finger, pad, axis or wrench axis uses this order: the engine seam, the sensors, the
controller, the metrics, the time series labels and the figures.
"""

#: Fingers in the order of every (..., 3) finger array: Barrett finger 1, finger 2, finger 3 (the thumb).
FINGER_NAMES = ("finger1", "finger2", "thumb")
#: Tactile pads (and the contact slots' pad ids): the three fingertips, then the palm.
PAD_NAMES = ("finger1", "finger2", "thumb", "palm")
PAD_FINGER1, PAD_FINGER2, PAD_THUMB, PAD_PALM = 0, 1, 2, 3
PAD_COUNT = 4
#: Pad id of a contact slot that touches no pad.
PAD_NONE = -1
#: Cartesian axes, and the components of a wrench [force; moment].
AXIS_NAMES = ("x", "y", "z")
WRENCH_COMPONENTS = ("fx", "fy", "fz", "mx", "my", "mz")
#: The grasp frame's six directions (control/margin.py): the torques about the grasp axis (thumb to the
#: midpoint of fingers 1 and 2), the finger-separation axis and their normal, then the forces along them.
GRASP_AXIS_NAMES = (
    "torque_grasp_axis",
    "torque_separation_axis",
    "torque_normal_axis",
    "force_grasp_axis",
    "force_separation_axis",
    "force_normal_axis",
)
