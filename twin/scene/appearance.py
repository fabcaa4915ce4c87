"""How a pedestrian looks (:class:`Appearance`): body, colours and clothes.

Shared by :mod:`twin.scene.pedestrian` (which draws appearances and builds the pedestrians) and
:mod:`twin.scene.human_texture` (which paints them), so that neither module imports the other for it.
"""
from __future__ import annotations

from dataclasses import dataclass

from twin.scene.human_model import library
from twin.validation import check_ranges


@dataclass(frozen=True)
class Appearance:
    """How one pedestrian looks: body, colours (RGB, 0–1) and clothes.

    Parameters
    ----------
    skin, hair, shirt, trousers, shoes : tuple
        Colours of the skin, hair, top, bottom garment and shoes.
    body : str | None
        Name of a baked body (:mod:`twin.scene.human_model`); None picks one of the pedestrian's kind
        with ``body_pick``.
    body_pick : float
        In [0, 1): which body of the kind, when ``body`` is None (0: the first, the average one).
    top_pattern : {"solid", "stripes", "checks", "jacket", "print"}
    pattern_rgb : tuple
        Second colour of the top's pattern (stripes, checks, the shirt under a jacket, the print).
    pattern_scale_m : float
        Stripe/check width, m.
    sleeves : {"long", "short", "none"}
    bottom : {"trousers", "shorts", "skirt"}
    tights : bool
        Dark tights under a skirt.
    hair_style : {"short", "long", "bald"}
    grain : float
        Relative std of the fabric/skin grain noise.
    pattern_seed : int
        Seed of the grain noise.
    """

    skin: tuple[float, float, float] = (0.80, 0.62, 0.50)
    hair: tuple[float, float, float] = (0.15, 0.10, 0.07)
    shirt: tuple[float, float, float] = (0.15, 0.30, 0.65)
    trousers: tuple[float, float, float] = (0.12, 0.12, 0.15)
    shoes: tuple[float, float, float] = (0.08, 0.08, 0.08)
    body: str | None = None
    body_pick: float = 0.0
    top_pattern: str = "solid"
    pattern_rgb: tuple[float, float, float] = (0.9, 0.9, 0.9)
    pattern_scale_m: float = 0.04
    sleeves: str = "long"
    bottom: str = "trousers"
    tights: bool = False
    hair_style: str = "short"
    grain: float = 0.04
    pattern_seed: int = 0

    def __post_init__(self) -> None:
        for name, allowed in (("top_pattern", TOP_PATTERNS), ("sleeves", SLEEVES), ("bottom", BOTTOMS),
                              ("hair_style", HAIR_STYLES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"appearance {name}={getattr(self, name)!r}: allowed {list(allowed)}")
        check_ranges("appearance", self, {"body_pick": (0.0, 1.0), "pattern_scale_m": (0.005, 0.5),
                                          "grain": (0.0, 0.5)})

    def body_for(self, kind: str):
        """The baked :class:`~twin.scene.human_model.Body` this appearance uses on a ``kind`` pedestrian."""
        lib = library()
        if self.body is not None:
            return lib.body(self.body)
        bodies = lib.of_kind(kind)
        return bodies[min(len(bodies) - 1, int(self.body_pick * len(bodies)))]


TOP_PATTERNS = ("solid", "stripes", "checks", "jacket", "print")
SLEEVES = ("long", "short", "none")
BOTTOMS = ("trousers", "shorts", "skirt")
HAIR_STYLES = ("short", "long", "bald")
