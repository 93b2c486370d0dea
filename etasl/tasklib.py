"""Task helpers of the seed's demonstrator (Appendix B): background joint postures and link collisions.

The same helpers back the Lua library ``task_library``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from .context import Context
from .expr import Vector, constant, origin
from .expr.types import Frame


def desired_joint_positions(ctx: Context, name: str, namedvalues: Mapping[str, float], K: float = 4.0,
                            weight: float = 1.0) -> None:
    """Soft constraints pulling each named joint to its value (background constraints when weight is low)."""
    for joint, value in namedvalues.items():
        ctx.constraint(name=f"{name}:{joint}", expr=ctx.get_scalar_expr(joint) - constant(float(value)),
                       K=K, weight=weight, priority=2)


@dataclass(frozen=True)
class Capsule:
    """A robot link modelled as a segment between two frames' origins, with a radius."""

    start: Frame
    end: Frame
    radius: float

    def points(self) -> tuple[Vector, Vector]:
        return origin(self.start), origin(self.end)


@dataclass(frozen=True)
class LinkPair:
    """Two capsules that must not come closer than ``margin`` (surface to surface)."""

    name: str
    a: Capsule
    b: Capsule


def link_distance(pair: LinkPair):
    """The surface distance of two capsules: segment-segment distance minus both radii."""
    from .geometric import distance_segment_segment

    a1, a2 = pair.a.points()
    b1, b2 = pair.b.points()
    distance, _, _ = distance_segment_segment(a1, a2, b1, b2)
    return distance - constant(pair.a.radius + pair.b.radius)


def collision_constraint(ctx: Context, name: str, pairs: Sequence[LinkPair], K: float = 4.0,
                         margin: float = 0.0, priority: int = 1) -> None:
    """CollisionConstraint{}: for each pair, a hard inequality keeping the capsules ``margin`` apart;
    the distance does not approach the margin faster than a first order system with time constant 1/K."""
    for pair in pairs:
        ctx.constraint(name=f"{name}:{pair.name}", expr=link_distance(pair), target_lower=margin, K=K,
                       priority=priority)
