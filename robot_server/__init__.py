"""Stage 4, the robot server: ``urdf`` builds the Stretch-with-iPhone URDF, ``kinematics`` the camera FK/IK on it.

``cli`` is ``robot-server`` (so far: ``robot-server urdf --out FILE``). The control loop, backends and remote inference of issue 6 are still to come.
"""
