"""Euro NCAP pedestrian scenarios from ASAM OpenSCENARIO XML 1.3 (``assets/ncap/``): a reader of exactly the
subset the shipped files use (:mod:`.xosc`, :mod:`.xodr`, :mod:`.expr`), their parameter variations
(:mod:`.variations`) and one concrete run on the twin (:mod:`.runner`). See ``docs/ncap.md``."""
from twin.scenarios.ncap.errors import ScenarioError

__all__ = ["ScenarioError"]
