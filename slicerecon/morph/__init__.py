"""2D morphs between two curves: the ball-map correspondence and its b-compatibility verdict
(paper, section 3 and appendix A), the split at coincident stretches (A.1), the five paths of
section 4.2, and one registry of morphs (the b-morphs and the baselines of section 2)."""

from .ballmap import BallMap, ball_map, gap_normals
from .compatibility import Compatibility, Failure, check_compatibility
from .morphs import MORPHS, Morph, MorphSpec, correspond, morph, register
from .overlaps import Overlaps, split_at_overlaps
from .paths import PATH_KINDS, make_path
from .relace import RepairedLacing, repair_lacing

__all__ = ["BallMap", "ball_map", "gap_normals", "Compatibility", "Failure",
           "check_compatibility", "MORPHS", "Morph", "MorphSpec", "correspond", "morph",
           "register", "Overlaps", "split_at_overlaps", "PATH_KINDS", "make_path",
           "RepairedLacing", "repair_lacing"]
