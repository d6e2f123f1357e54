"""Fakes at the hardware edge only: the ``stretch_body`` and ``record3d`` APIs, so the real backends' code
paths (import, startup, commands, status, callbacks) run in tests without a robot or a phone."""
