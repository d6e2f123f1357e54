"""Fakes at the hardware edge only: ``stretch_body`` 0.7.31 and ``record3d`` 1.4.1, so the real backends' code
paths (import, startup, commands, status threads, callbacks) run in tests without a robot or a phone. Each
modelled behaviour names the real source it mirrors; ``hardware_api.json`` (written from the real wheels by
``scripts/hardware_api.py``) lets ``tests/test_robot_conformance.py`` check every name and signature the
backends and these fakes use. ``site/`` makes the stretch_body fake importable as ``stretch_body`` in a
subprocess (``PYTHONPATH=tests:tests/fakes/site``)."""
