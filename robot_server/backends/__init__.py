"""Robot backends behind ``robot_server.interfaces.Robot``: ``sim`` (MuJoCo) and ``stretch`` (stretch_body)."""
