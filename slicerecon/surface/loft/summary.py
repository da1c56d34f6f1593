"""What a loft did: :class:`LoftSummary`, the treatments its groups took, the pairing's
events, the pairs that were not b-compatible, what the repair changed and what is left."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["LoftSummary", "RELACED", "SPLIT", "SPLIT_RELACED", "BMORPH_TREATMENTS"]

#: The treatment of a ``1-1`` pair that is b-morphed once the short stretches where it fails
#: the b-compatibility check are re-laced (:func:`slicerecon.morph.relace.repair_lacing`).
#: No comma in it: the CLI lists treatments separated by commas.
RELACED = "b-morph re-laced locally"

#: The treatment of a ``1-1`` pair whose loops share stretches, b-morphed as the strokes
#: between them with the stretches standing as vertical walls (appendix A.1,
#: :func:`slicerecon.morph.overlaps.lacing_at_overlaps`); and of one whose strokes were
#: then re-laced where they fail the check.
SPLIT = "b-morph split at overlaps"
SPLIT_RELACED = "b-morph split at overlaps and re-laced"

#: Every treatment of a ``1-1`` pair that is a b-morph slab.
BMORPH_TREATMENTS = ("b-morph", RELACED, SPLIT, SPLIT_RELACED)


@dataclass
class LoftSummary:
    """What the loft did: how many groups took which treatment, and the pairs that were not b-compatible."""

    treatments: dict = field(default_factory=dict)
    events: dict = field(default_factory=dict)
    incompatible: list = field(default_factory=list)  # (k, lower index, upper index, reason)
    repairs: dict = field(default_factory=dict)        # what the check-and-repair changed
    problems: list | None = None                       # what the check found at the end
    check_seconds: float = 0.0  # time spent checking, all rounds (not in as_dict: a timing)

    def count(self, key: str, n: int = 1) -> None:
        self.treatments[key] = self.treatments.get(key, 0) + n

    def line(self) -> str:
        """One line for the CLI."""
        parts = [f"{v} {k}" for k, v in sorted(self.treatments.items())]
        line = ", ".join(parts) if parts else "nothing lofted"
        if self.repairs:
            line += " (repaired: " + ", ".join(f"{v} {k}" for k, v in self.repairs.items()) + ")"
        return line

    def as_dict(self) -> dict:
        return {"treatments": dict(self.treatments), "events": dict(self.events),
                "not_b_compatible": len(self.incompatible), "repairs": dict(self.repairs),
                "problems": self.problems}
