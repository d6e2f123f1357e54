"""Stage 4, the robot server: ``urdf`` builds the Stretch-with-iPhone URDF, ``kinematics`` the camera FK/IK on it.

The control loop, backends, remote inference and CLI of issue 6 are still to come.
"""
