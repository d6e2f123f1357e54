"""Stage 4, the robot server: the process on the Stretch's computer that runs a trained policy.

``urdf`` builds the Stretch-with-iPhone URDF and ``kinematics`` the camera FK/IK on it; ``planner`` turns an
action into joint targets through ``safety``; ``loop`` is the synchronous observe -> act -> move loop over
the ``interfaces`` (robots in ``backends``, cameras in ``cameras``); ``episode_log`` records every episode;
``remote`` serves the policy from another computer; ``runner`` and ``cli`` are ``robot-server``.
"""
