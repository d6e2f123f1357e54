"""Stage 4, the robot server: the process on the Stretch's computer that runs a trained policy.

The robot it drives is described in ``hardware.stretch`` (joints, limits, the Stretch-with-iPhone URDF);
``kinematics`` is the camera FK/IK on that URDF; ``planner`` turns an action into joint targets through
``safety``; ``loop`` is the synchronous observe -> act -> move loop over the ``interfaces`` (a folder per
robot in ``robots``, per camera in ``cameras``, chosen by type in ``registry``; only ``robots.sim`` and
``cameras.sim`` import the simulator); ``episode_log`` records every episode; ``remote`` serves the policy from another computer;
``runner`` and ``cli`` are ``robot-server``.
"""
