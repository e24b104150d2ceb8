"""The right arm's joint names and limits the motion and protocol tests plan against: Baxter's
position limits and jerk-limited rates of our own choosing, fixed here so that the tests do not
move when the shipped limits (robots/baxter/arm_limits.toml) are retuned."""

from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits

NAMES = tuple(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))
LIMITS = JointLimits(
    names=NAMES,
    lower=[-1.70, -2.147, -3.05, -0.05, -3.059, -1.57, -3.059],
    upper=[1.70, 1.047, 3.05, 2.618, 3.059, 2.094, 3.059],
    velocity=[1.5, 1.5, 1.5, 1.5, 4.0, 4.0, 4.0],
    acceleration=[3.5] * 7,
    jerk=[30.0] * 7,
)
