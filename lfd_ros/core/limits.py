"""The Franka Panda's joint torque limits (data sheet), shared by the robot model, the
simulation and the control law. Numpy only: the law imports it without Pinocchio."""
import numpy as np

__all__ = ['TORQUE_LIMITS', 'TORQUE_RATE_LIMIT']

#: Joint torque limits [Nm] per joint (Franka data sheet).
TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Torque rate limit [Nm/s] per joint (Franka data sheet).
TORQUE_RATE_LIMIT = 1000.0

__all__ += ['JOINT_VELOCITY_LIMITS', 'Q_LOWER', 'Q_UPPER', 'TCP_SPEED_LIMIT']
#: Joint velocity limits [rad/s] (Franka data sheet; libfranka's limits).
JOINT_VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
#: Joint position limits [rad] (data sheet; the same as robot_model.Q_LOWER / Q_UPPER).
Q_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: Cartesian (TCP) translational speed limit [m/s] (data sheet, libfranka).
TCP_SPEED_LIMIT = 1.7
