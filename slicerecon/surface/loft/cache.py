"""What a loft keeps between its repair rounds, and the record of which piece made what.

The cache holds, by key, what depends on the contours alone (the pairing, ball-maps,
level-set speeds, medial targets) and every piece as made (:func:`_replayed`); a round
replays the pieces whose key it meets again.  :class:`_Pieces` is one round's mesh, piece
by piece: the builder, each piece's key, and the cache key it was made or replayed under.
"""

from __future__ import annotations

from .builder import MeshBuilder


# the cache keys of what depends on the loops alone (shared by _loft_once and _prefetch)
def _group_key(k, lower, upper):
    return ("group", k, tuple(lower), tuple(upper))


def _speeds_key(k, lower, upper, hole):
    return ("level-set speeds", k, tuple(lower), tuple(upper), hole)


def _medial_key(k, region):
    return ("medial", k, tuple(region))


def _replayed(builder, cache, key, make):
    """Run ``make()`` (which adds one piece to ``builder``) once per ``key``; replay it after.

    A piece may reference the vertices that were in the builder before it (the contours',
    added first and in the same order every round) and its own; it is stored with its own
    vertices renumbered from zero and the others as ``-(id + 1)``.
    """
    if key not in cache:
        mark = builder.mark()
        out = make()
        cache[key] = (builder.since(mark), out)
        return out
    piece, out = cache[key]
    builder.replay(piece)
    return out


class _Pieces:
    """One round's mesh, piece by piece: a :class:`.builder.MeshBuilder` whose faces carry
    the index of their piece in ``keys``, and ``made_by``, piece key -> the cache key it
    was made or replayed under (its signature, :func:`.rounds._piece_signatures`)."""

    def __init__(self, cache: dict, made_by: dict | None = None):
        self.builder = MeshBuilder()
        self.cache = cache
        self.keys: list = []
        self.made_by = {} if made_by is None else made_by

    def own(self, key) -> None:
        """The faces added from now on belong to the piece ``key``."""
        self.keys.append(key)
        self.builder.owner = len(self.keys) - 1

    def replayed(self, cache_key, make):
        """:func:`_replayed` for the piece being made (the last one owned); its cache key
        says what it is."""
        self.made_by[self.keys[-1]] = cache_key
        return _replayed(self.builder, self.cache, cache_key, make)
