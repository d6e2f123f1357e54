"""Stage placeholder: see the open issue for robot_server; nothing is implemented here yet."""
