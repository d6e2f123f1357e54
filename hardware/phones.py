"""The iPhone Pro models the Stick and the robot mount are built for (millimetres).

Body height x width x depth are Apple's published tech-spec dimensions. Apple publishes no camera,
LiDAR or button coordinates for the public, so those values (and the corner radius) are ESTIMATES
measured off product photographs and cases: good to about a millimetre, which the pocket clearance
and the camera window's margin absorb. A user with calipers can give exact values with
``hardware build --lens-from-top/--lens-from-side`` (see hardware/README.md).

Frame words used below, looking at the phone's back (glass side) with its top edge up: the camera
cluster sits in the top corner on the side-button edge ("lens edge"); the volume/action buttons are on
the opposite ("far") edge.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class Button:
    """A button on one long edge: ``edge`` is ``"lens"`` (side button, Camera Control) or ``"far"``
    (volume, action / ring switch); ``from_top`` its centre's distance from the top edge; ``length`` along the edge."""

    name: str
    edge: str
    from_top: float
    length: float


@dataclass(frozen=True)
class Phone:
    name: str
    height: float  # long side (Apple: "Height")
    width: float
    depth: float
    corner_radius: float  # estimated
    lens_from_top: float  # main (1x wide) lens centre from the top edge, estimated
    lens_from_side: float  # ... from the lens edge, estimated
    bump_inset: float  # camera bump's outline from the top edge and the lens edge, estimated
    bump_size: tuple[float, float]  # along the height, across the width, estimated
    bump_height: float  # how far the bump stands proud of the back glass, estimated
    lidar_from_top: float  # estimated
    lidar_from_side: float  # estimated
    buttons: tuple[Button, ...]  # estimated positions

    @property
    def size(self) -> tuple[float, float, float]:
        return (self.height, self.width, self.depth)


def _buttons(action: str, first: float, camera_control: float | None = None) -> tuple[Button, ...]:
    """Apple's layout since the 12 Pro: side button on the lens edge; ring switch or action button, then
    volume up and down on the far edge; the 16 Pro and later add Camera Control low on the lens edge."""
    buttons = (
        Button("side", "lens", first + 20.0, 19.0),
        Button(action, "far", first, 8.0),
        Button("volume up", "far", first + 15.0, 10.0),
        Button("volume down", "far", first + 28.0, 10.0),
    )
    if camera_control is not None:
        buttons += (Button("camera control", "lens", camera_control, 19.0),)
    return buttons


def _phone(name, height, width, depth, lens, bump, bump_height, buttons, corner=10.5) -> Phone:
    inset = 4.5
    lidar = (inset + bump[0] - 7.5, inset + bump[1] - 7.5)  # the LiDAR sits in the bump's inner corner
    return Phone(name, height, width, depth, corner, lens[0], lens[1], inset, bump, bump_height, *lidar, buttons)


PHONES: dict[str, Phone] = {
    p.name: p
    for p in (
        _phone("iPhone 12 Pro", 146.7, 71.5, 7.4, (14.0, 14.0), (36.5, 36.5), 1.8, _buttons("ring switch", 24.0)),
        _phone("iPhone 12 Pro Max", 160.8, 78.1, 7.4, (15.0, 15.0), (40.0, 40.0), 2.0, _buttons("ring switch", 25.0)),
        _phone("iPhone 13 Pro", 146.7, 71.5, 7.65, (15.5, 15.5), (39.0, 39.0), 3.6, _buttons("ring switch", 24.0)),
        _phone("iPhone 13 Pro Max", 160.8, 78.1, 7.65, (15.5, 15.5), (39.0, 39.0), 3.6, _buttons("ring switch", 25.0)),
        _phone("iPhone 14 Pro", 147.5, 71.5, 7.85, (16.5, 16.0), (41.0, 39.0), 4.2, _buttons("ring switch", 24.0)),
        _phone("iPhone 14 Pro Max", 160.7, 77.6, 7.85, (16.5, 16.0), (41.0, 39.0), 4.2, _buttons("ring switch", 25.0)),
        _phone("iPhone 15 Pro", 146.6, 70.6, 8.25, (16.5, 16.0), (40.5, 38.0), 4.2, _buttons("action", 24.0)),
        _phone("iPhone 15 Pro Max", 159.9, 76.7, 8.25, (17.0, 16.5), (42.0, 40.0), 4.2, _buttons("action", 25.0)),
        _phone(
            "iPhone 16 Pro",
            149.6,
            71.5,
            8.25,
            (16.5, 16.0),
            (41.0, 39.0),
            4.5,
            _buttons("action", 25.0, camera_control=100.0),
        ),  # fmt: skip
        _phone(
            "iPhone 16 Pro Max",
            163.0,
            77.6,
            8.25,
            (17.0, 16.5),
            (42.0, 40.0),
            4.5,
            _buttons("action", 26.0, camera_control=108.0),
        ),  # fmt: skip
        # The 17 Pro's camera "plateau" runs across the whole back: the bump is modelled full width.
        _phone(
            "iPhone 17 Pro",
            150.0,
            71.9,
            8.75,
            (17.0, 17.0),
            (40.0, 62.9),
            3.5,
            _buttons("action", 25.0, camera_control=101.0),
        ),  # fmt: skip
        _phone(
            "iPhone 17 Pro Max",
            163.4,
            78.0,
            8.75,
            (17.5, 17.5),
            (42.0, 69.0),
            3.5,
            _buttons("action", 26.0, camera_control=109.0),
        ),  # fmt: skip
    )
}

# The phone the simulator draws (its body box) and the default of `hardware build`: the original Dobb-E
# code was written around an iPhone 13 Pro-sized body.
DEFAULT_PHONE = "iPhone 13 Pro"


def phone(name: str) -> Phone:
    """The table's row for ``name`` (case and spaces forgiven), or a ValueError listing the known models."""
    key = " ".join(name.split()).lower()
    for p in PHONES.values():
        if p.name.lower() == key:
            return p
    raise ValueError(f"unknown phone {name!r}; known: {', '.join(PHONES)}")


def with_lens(p: Phone, from_top: float | None = None, from_side: float | None = None) -> Phone:
    """``p`` with a measured main-lens position (mm) instead of the table's estimate."""
    return replace(p, lens_from_top=p.lens_from_top if from_top is None else from_top,
                   lens_from_side=p.lens_from_side if from_side is None else from_side)  # fmt: skip
