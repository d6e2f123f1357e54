"""``stretch_body`` for a subprocess (``PYTHONPATH=tests:tests/fakes/site``): the fake in ``fakes.stretch_body``."""
