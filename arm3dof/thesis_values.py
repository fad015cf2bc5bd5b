"""Numbers the thesis prints (chapters 4 and 5), the one home of every printed value we compare with.

The tuners' reports and `arm3dof report` both put them next to ours, so they sit below both
(see the README's Architecture section). Sources: thesis-notes.md.
"""

from __future__ import annotations

#: Table 5.2 (and section 5.2's text): omega0 = 7.5 rad/s, xi = 0.74
MPC_PARAMETERS = {"p": 0.13925, "w": 5.6329e-4, "alpha": 56.25, "beta": 11.1}

#: Table 5.1: PIDGA gains and the GA's best fitness (section 4.4)
PIDGA_GAINS = {
    "kp": (59.8715, 57.1300, 59.8410),
    "ki": (0.0023, 0.2977, 0.1017),
    "kd": (9.7203, 8.8529, 9.6193),
}
PIDGA_FITNESS = 0.5607

#: Tables 5.3-5.5: rise time [s], settling time [s], overshoot [%] per joint
STEP_METRICS = {
    "pid": {
        "rise_time": (0.2527, 0.2410, 0.2500),
        "settling_time": (0.6608, 0.7101, 0.6677),
        "overshoot": (3.7214, 5.9657, 4.0252),
    },
    "mpc": {
        "rise_time": (0.3168, 0.3168, 0.3168),
        "settling_time": (0.5161, 0.5161, 0.5161),
        "overshoot": (0.275, 0.275, 0.275),
    },
}

#: Tables 5.6-5.8: torque at t = 0, amplitude (max - min) and peak [N m] per joint
TORQUES = {
    "pid": {
        "start": (23.776, -8.8490, 2.0723),
        "amplitude": (25.8143, 13.7531, 9.3882),
        "peak": (24.8649, -8.8917, -7.3159),
    },
    "mpc": {
        "start": (22.3378, -8.4406, 2.1466),
        "amplitude": (23.0365, 12.7277, 8.4515),
        "peak": (22.9040, -8.4805, -6.3049),
    },
}

#: Tables 5.6-5.8: initial synthetic control chi(0) [rad/s^2]
CHI_START = {"pid": (94.0459, -29.9132, -46.999), "mpc": (88.3573, -29.4524, -44.1786)}

#: Table 5.9: final error [rad] (MPC printed as ~0)
FINAL_ERROR = {"pid": (-0.00001, 0.0004, 0.0002), "mpc": (0.0, 0.0, 0.0)}

#: Section 5.3 / conclusions: MPC with payload pulse + vibration noise
DISTURBANCE_CASE = {
    "rise_time": (0.3006, 0.3006, 0.3006),
    "settling_time": (5.8066, 5.8958, 5.8682),
    "overshoot": (9.1653, 3.1043, 3.1079),
}

#: Table 4.1: omega0 -> (tau1 min, tau1 max, tau2 min, tau2 max, tau3 min, tau3 max) [N m]
TABLE_4_1 = {
    1.0: (0.5907, 1.8781, 3.4374, 4.6677, 0.0081, 1.2426),
    4.0: (-0.1925, 8.5645, 0.9385, 3.5709, -2.7859, 1.4880),
    7.0: (-0.2244, 20.2442, -6.7606, 3.8747, -5.8180, 2.0280),
    7.5: (-0.2259, 22.909, -8.4806, 4.0099, -6.3164, 2.1466),
    10.0: (-0.1892, 39.8488, -18.860, 4.9641, -8.7970, 2.8625),
}

#: Chapter 5 forward-kinematics checks
FK_POSES = {
    "(pi/2, -pi/6, -pi/4)": {"position": (0.0, 0.5624, -0.5830)},
    "(0, 0, 0)": {"position": (1.0, 0.0, 0.15)},
}

#: Chapter 5: the rotation rows of the target pose (pi/2, -pi/6, -pi/4), Corke SerialLink
FK_TARGET_ROTATION = ((0.0, 0.0, 1.0), (0.2588, 0.9659, 0.0), (-0.9659, 0.2588, 0.0))
#: Chapter 5: the "end effector coordinates at 000" as printed (they repeat the target pose's)
FK_TEXT_AT_ZERO = (0.0, 0.5624, -0.5830)
#: Appendix B: ``Rob.ikine(T, [0 0 0], ...)`` of the pose at theta = 0 returns (0, 0, 0) [deg]
IKINE_AT_ZERO = (0.0, 0.0, 0.0)

#: Section 5.2 (Figs. 5.10-5.12): chi's extreme after t = 0 [rad/s^2], per joint
CHI_EXTREME_AFTER_START = {"pid": (-28.8723, 9.6662, 14.5588), "mpc": (-23.1317, 7.7106, 11.5658)}

#: Fig. 5.19 (a): tau1 [N m] at qd1 = 3 rad/s, on the way up and on the way down
TAU1_AT_QD1_3 = {"mpc": (22.1420, 2.6340), "pid": (24.5561, 2.46742)}

#: Eq. 3.76 (text) against Appendix B (code): m11 = c0 + cC2 C2^2 + cC23 C23^2 + cX C2 C23 [kg m^2]
M11_EQ_3_76 = {"c0": 0.0028, "C2^2": 0.1875, "C23^2": 0.0625, "C2 C23": 0.0625}
