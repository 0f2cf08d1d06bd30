"""PyBullet simulation shared by the robot bridge (the simulated robot) and the planner.

One world convention for both: z up, table top at z = 0, the same object collision shapes and
the same gripper models, so a grasp the planner scores is the grasp the robot executes.
"""
