"""The alignment marks: a ring on the mask, a cross on the panel.

All sizes are in pixels of the camera that images the marks; :attr:`MarkSpec.pixel_pitch`
converts them to metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import positive
from ..exceptions import ParameterError

POLARITIES = ("dark", "bright")
#: largest mark size [px] (ring radius, cross length): a mark must fit a camera frame
MAX_MARK_PX = 4096.0


@dataclass(frozen=True)
class MarkSpec:
    """Geometry and polarity of the two marks.

    Args:
        ring_outer_radius: outer radius of the mask ring [px].
        ring_width: radial width of the ring band [px]; the hole radius is
            ``ring_outer_radius - ring_width``.
        cross_length: length of each of the two cross bars, end to end [px].
        cross_width: width of each cross bar [px].
        polarity: ``"dark"`` (dark marks on a bright background, the paper's case) or
            ``"bright"``.
        pixel_pitch: object-side size of one pixel [m/px].

    Raises:
        ParameterError: a size that is not a finite number in (0, :data:`MAX_MARK_PX`], a
            band or bar as wide as its mark, or an unknown polarity.
    """

    ring_outer_radius: float = 100.0
    ring_width: float = 20.0
    cross_length: float = 100.0
    cross_width: float = 20.0
    polarity: str = "dark"
    pixel_pitch: float = 10e-6

    def __post_init__(self) -> None:
        for name in ("ring_outer_radius", "ring_width", "cross_length", "cross_width",
                     "pixel_pitch"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        for name in ("ring_outer_radius", "cross_length"):
            if getattr(self, name) > MAX_MARK_PX:
                raise ParameterError(f"{name} must be <= {MAX_MARK_PX:g} px, got "
                                     f"{getattr(self, name)!r}", name=name,
                                     value=getattr(self, name))
        if self.ring_width >= self.ring_outer_radius:
            raise ParameterError(
                f"ring_width must be < ring_outer_radius, got {self.ring_width} >= "
                f"{self.ring_outer_radius}", name="ring_width", value=self.ring_width)
        if self.cross_width >= self.cross_length:
            raise ParameterError(
                f"cross_width must be < cross_length, got {self.cross_width} >= "
                f"{self.cross_length}", name="cross_width", value=self.cross_width)
        if not isinstance(self.polarity, str) or self.polarity not in POLARITIES:
            raise ParameterError(f"polarity must be one of {POLARITIES}, got {self.polarity!r}",
                                 name="polarity", value=self.polarity)

    @classmethod
    def paper(cls) -> MarkSpec:
        """The paper's marks at 10 µm/px: ring Ø 2 mm, 0.2 mm wide; cross 1 mm, 0.2 mm wide."""
        return cls()

    @property
    def ring_inner_radius(self) -> float:
        """Radius of the ring's hole [px]."""
        return self.ring_outer_radius - self.ring_width

    @property
    def ring_mid_radius(self) -> float:
        """Radius of the ring band's centre line [px]."""
        return self.ring_outer_radius - 0.5 * self.ring_width

    @property
    def ring_area(self) -> float:
        """Area of the ring band [px²]."""
        return math.pi * (self.ring_outer_radius**2 - self.ring_inner_radius**2)

    @property
    def cross_area(self) -> float:
        """Area of the cross (two bars minus their common square) [px²]."""
        return 2.0 * self.cross_length * self.cross_width - self.cross_width**2

    @property
    def cross_extent(self) -> float:
        """Distance from the cross centre to its farthest corner [px]."""
        return math.hypot(0.5 * self.cross_length, 0.5 * self.cross_width)

    @property
    def dark(self) -> bool:
        """True for dark marks on a bright background."""
        return self.polarity == "dark"

    def scaled(self, factor: float) -> MarkSpec:
        """The same marks imaged ``factor`` times larger (pixel pitch divided by ``factor``)."""
        f = positive(factor, "factor")
        return MarkSpec(self.ring_outer_radius * f, self.ring_width * f, self.cross_length * f,
                        self.cross_width * f, self.polarity, self.pixel_pitch / f)
