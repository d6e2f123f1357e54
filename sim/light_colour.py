"""The colour of light: a black body's RGB at a colour temperature, and a lamp's tint relative to the scene's
neutral lamp. Shared by the "another day" lighting (``sim.conditions``) and the numbered homes (``sim.homes``)."""

from __future__ import annotations

import numpy as np

KELVIN_FIT = (1000.0, 40000.0)  # the colour temperatures kelvin_rgb's fit covers
# The scene's lamps are white as modelled; a day's lamp is coloured relative to a neutral-white 4000 K lamp, so
# that the documented 2700-6500 K lies on both sides of it: below 4000 K warmer (redder), above cooler (bluer).
NOMINAL_LAMP_K = 4000.0
LAMP_K = (2700.0, 6500.0)  # a day's lamp at severity 1: incandescent to daylight


def kelvin_rgb(kelvin: float) -> np.ndarray:
    """RGB gains of a black body at ``kelvin`` relative to daylight (6500 K -> 1, 1, 1), after Tanner
    Helland's fit to Mitchell Charity's black-body table (the usual approximation in renderers); defined on
    ``KELVIN_FIT`` (below it the fit's logarithms leave their domain)."""
    if not KELVIN_FIT[0] <= kelvin <= KELVIN_FIT[1]:
        raise ValueError(f"colour temperature {kelvin:g} K is outside {KELVIN_FIT[0]:g}-{KELVIN_FIT[1]:g} K")

    def raw(k: float) -> np.ndarray:
        t = k / 100.0
        r = 255.0 if t <= 66 else 329.698727446 * (t - 60) ** -0.1332047592
        g = 99.4708025861 * np.log(t) - 161.1195681661 if t <= 66 else 288.1221695283 * (t - 60) ** -0.0755148492
        b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.5177312231 * np.log(t - 10) - 305.0447927307)
        return np.clip(np.array([r, g, b]), 0.0, 255.0)

    return raw(kelvin) / raw(6500.0)


def lamp_tint(kelvin: float) -> np.ndarray:
    """The RGB factor that turns the nominal (white, ``NOMINAL_LAMP_K``) lamp into one at ``kelvin``."""
    return kelvin_rgb(kelvin) / kelvin_rgb(NOMINAL_LAMP_K)
