"""Robot backends behind ``robot_server.interfaces.Robot``: ``sim`` (MuJoCo) and ``stretch`` (stretch_body),
chosen by ``robot=`` through ``robot_server.registry`` (which imports ``sim`` only for ``robot=sim``)."""
