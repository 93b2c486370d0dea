"""The distance between two convex shapes on two frames, as an expression a constraint can bound.

With G1 = F1 P1 and G2 = F2 P2 the poses of the shapes' coal geometries (P turns coal's axis z onto
a capsule's, cylinder's or cone's axis; else it is the identity), n the unit normal from shape 1 to
shape 2, and p1, p2 their witness points (the closest points; when they overlap, the points of
deepest penetration) in the coordinates of G1 and G2:

    d = n . (G2 p2 - G1 p1) - (radius1 + radius2 + the MultiSpheres' radii)

n, p1, p2 are refreshed from coal at the current state before every evaluation (a provider,
``Spec.providers``) and enter the expression as input channels ``collision:<pair>:normal``,
``:point1``, ``:point2``. So d is exact at the current configuration, negative when the shapes
overlap, and its derivative is the derivative of the distance: the witness points slide on the
surfaces, but to first order that does not change d (the envelope theorem), so within a tick they
are constants. Everything else of d is an ordinary expression: the compiled problem stays one
CasADi function, and a spec document holds the pairs as data (``section.py``).

``radius`` sweeps a shape by a sphere (its surface moves out by the radius). ``margin`` is the
original's margin that made its GJK (Bullet's) robust; coal's GJK and EPA need none, so a margin is
checked (a number >= 0) and recorded, and does not change d. A constraint keeps a clearance with
``target_lower``, as in the original's examples.

An ``initial_value`` of a distance is refused: initial values are frozen before the witness points
of the same tick are computed.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any

import casadi as ca
import coal
import numpy as np

from ..errors import ControllerError, SpecError
from ..expr import Double, Expr, Frame, Vector, constant, dot
from ..expr.evaluate import expand_aux
from ..expr.types import type_name
from .shapes import Shape

CHANNEL_PREFIX = "collision:"
_CHANNELS = ("normal", "point1", "point2")
#: GJK (shapes apart): coal's default 1e-6 leaves errors of ~1e-7 m between curved shapes; 1e-9 costs
#: ~0.3 us a pair. EPA (overlapping shapes) keeps coal's default: at 1e-9 it fails now and then between
#: curved shapes (measured: 28 of 1196 overlapping poses of a hull and a cylinder jumped by > 1 mm).
GJK_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class CollisionPair:
    """Two shapes on two frames; ``distance`` is its expression, ``channels`` the names of the input
    channels that hold n, p1 and p2."""

    name: str
    frame1: Frame
    shape1: Shape
    radius1: float
    margin1: float
    frame2: Frame
    shape2: Shape
    radius2: float
    margin2: float
    distance: Double

    @property
    def channels(self) -> tuple[str, str, str]:
        return tuple(f"{CHANNEL_PREFIX}{self.name}:{c}" for c in _CHANNELS)  # type: ignore[return-value]


def distance_between(ctx: Any, frame1: Any, shape1: Shape, radius1: float, margin1: float,
                     frame2: Any, shape2: Shape, radius2: float, margin2: float) -> Double:
    """distance_between(F1, shape1, radius1, margin1, F2, shape2, radius2, margin2) of the original,
    with the context first: the signed distance of the two shapes (see the module docstring)."""
    where = "distance_between"
    frame1, frame2 = _frame(frame1, "frame1", where), _frame(frame2, "frame2", where)
    for shape, name in ((shape1, "shape1"), (shape2, "shape2")):
        if not isinstance(shape, Shape):
            raise SpecError(f"{where}: {name} must be a shape (Box, Sphere, CapsuleZ, ...), got {type_name(shape)}")
    r1, r2 = _nonnegative(radius1, "radius1", where), _nonnegative(radius2, "radius2", where)
    m1, m2 = _nonnegative(margin1, "margin1", where), _nonnegative(margin2, "margin2", where)
    if frame1.is_constant() and frame2.is_constant():  # nothing moves: the distance is a number
        return Double(_fixed_distance(frame1, shape1, frame2, shape2) - _offset(r1, r2, shape1, shape2))
    ctx._check_variables_known((frame1, f"{where}: frame1"), (frame2, f"{where}: frame2"))
    provider = _provider_of(ctx)
    name = f"collision{len(provider.pairs) + 1}"
    normal, point1, point2 = (ctx.create_input_channel_vector(f"{CHANNEL_PREFIX}{name}:{c}", d)
                              for c, d in zip(_CHANNELS, ((0.0, 0.0, 1.0), None, None)))
    return provider.add(CollisionPair(name, frame1, shape1, r1, m1, frame2, shape2, r2, m2,
                                      _expression(frame1, frame2, normal, point1, point2, r1, r2, shape1, shape2)))


def attach_pair(ctx: Any, name: str, frame1: Expr, shape1: Shape, radius1: float, margin1: float,
                frame2: Expr, shape2: Shape, radius2: float, margin2: float) -> Double:
    """A pair on input channels the context has already (a spec document being read); returns its distance."""
    where = f"collision pair {name!r}"
    frame1, frame2 = _frame(frame1, "frame1", where), _frame(frame2, "frame2", where)
    r1, r2 = _nonnegative(radius1, "radius1", where), _nonnegative(radius2, "radius2", where)
    m1, m2 = _nonnegative(margin1, "margin1", where), _nonnegative(margin2, "margin2", where)
    provider = _provider_of(ctx)
    if any(p.name == name for p in provider.pairs):
        raise SpecError(f"{where}: a collision pair of this name exists already")
    vectors = []
    for channel_name in (f"{CHANNEL_PREFIX}{name}:{c}" for c in _CHANNELS):
        channel = ctx.inputs.get(channel_name)
        if channel is None or channel.type_name != "Vector":
            raise SpecError(f"{where}: needs the Vector input channel {channel_name!r}, which the spec does not have")
        vectors.append(channel.expr)
    normal, point1, point2 = vectors
    d = _expression(frame1, frame2, normal, point1, point2, r1, r2, shape1, shape2)
    return provider.add(CollisionPair(name, frame1, shape1, r1, m1, frame2, shape2, r2, m2, d))


def collision_pairs(spec: Any) -> tuple[CollisionPair, ...]:
    """The collision pairs of a spec, in declaration order."""
    for provider in spec.providers:
        if isinstance(provider, CollisionPairs):
            return tuple(provider.pairs)
    return ()


def _expression(frame1: Frame, frame2: Frame, normal: Vector, point1: Vector, point2: Vector, r1: float, r2: float,
                shape1: Shape, shape2: Shape) -> Double:
    gap = _placed(frame2, shape2) * point2 - _placed(frame1, shape1) * point1
    return dot(normal, gap) - constant(_offset(r1, r2, shape1, shape2))


def _offset(r1: float, r2: float, shape1: Shape, shape2: Shape) -> float:
    """What d subtracts from the distance of the shapes' coal geometries."""
    return r1 + r2 + shape1.sweep + shape2.sweep


def _placed(frame: Frame, shape: Shape) -> Frame:
    """The pose of the shape's coal geometry (coal's axis z on a capsule's, cylinder's or cone's axis)."""
    if np.array_equal(shape.placement, np.eye(4)):
        return frame
    return frame * constant(shape.placement)


def _frame(value: Any, name: str, where: str) -> Frame:
    if not isinstance(value, Frame):
        raise SpecError(f"{where}: {name} must be a Frame expression, got {type_name(value)}")
    return value


def _nonnegative(value: Any, name: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise SpecError(f"{where}: {name} must be a number, got {type_name(value)}")
    if not (math.isfinite(value) and value >= 0):
        raise SpecError(f"{where}: {name} = {value} must be a finite number >= 0")
    return float(value)


def _provider_of(ctx: Any) -> "CollisionPairs":
    for provider in ctx.providers:
        if isinstance(provider, CollisionPairs):
            return provider
    return ctx.add_provider(CollisionPairs())


def _fixed_distance(frame1: Frame, shape1: Shape, frame2: Frame, shape2: Shape) -> float:
    poses = []
    for frame, shape in ((frame1, shape1), (frame2, shape2)):
        pose = np.array(ca.evalf(_placed(frame, shape).sx), dtype=float)
        poses.append(coal.Transform3s(pose[:, :3], pose[:, 3]))
    return float(coal.distance(shape1.geometry, poses[0], shape2.geometry, poses[1], _request(), coal.DistanceResult()))


def _request() -> coal.DistanceRequest:
    request = coal.DistanceRequest()
    request.gjk_tolerance = GJK_TOLERANCE
    return request


class CollisionPairs:
    """The provider of a spec's collision pairs: before each evaluation, it evaluates the shapes'
    poses (one CasADi call for all pairs), asks coal for each pair's witness points and writes n, p1,
    p2 into the controller's state z."""

    def __init__(self) -> None:
        self.pairs: list[CollisionPair] = []
        self._bindings: weakref.WeakKeyDictionary[Any, _Binding] = weakref.WeakKeyDictionary()

    def add(self, pair: CollisionPair) -> Double:
        self.pairs.append(pair)
        return pair.distance

    def update(self, controller: Any) -> None:
        binding = self._bindings.get(controller)
        if binding is None:
            binding = self._bindings[controller] = _Binding(tuple(self.pairs), controller)
        binding.update(controller)

    def __repr__(self) -> str:
        return f"CollisionPairs({', '.join(p.name for p in self.pairs)})"


class _Binding:
    """What one controller needs to refresh the pairs: the compiled poses of the shapes, and where
    n, p1, p2 live in z."""

    def __init__(self, pairs: tuple[CollisionPair, ...], controller: Any):
        layout = controller.layout
        _refuse_initial_values_of(pairs, controller.spec)
        self.pairs = [p for p in pairs if _evaluable(p, layout)]  # the others are used by nothing
        poses = []
        for pair in self.pairs:
            for frame, shape in ((pair.frame1, pair.shape1), (pair.frame2, pair.shape2)):
                placed = _placed(frame, shape)
                sx = expand_aux(placed.sx, tuple(a for a in placed.aux if a.kind == "constant"))
                poses += [ca.vec(sx[:, :3].T), sx[:, 3]]  # R row by row (a C-ordered view), then p
        self.out = np.zeros(24 * len(self.pairs))
        self.z: np.ndarray | None = None
        if self.pairs:
            function = ca.Function("collision_poses", [layout.z], [ca.densify(ca.vertcat(*poses))], {"cse": True})
            self._buffer, self._call = function.buffer()
            self._buffer.set_res(0, self.out.data)  # a memoryview of the array
        out = self.out
        self.views = [tuple(out[24 * k + o:24 * k + o + n].reshape(shape) for o, n, shape in
                            ((0, 9, (3, 3)), (9, 3, (3,)), (12, 9, (3, 3)), (21, 3, (3,))))
                      for k in range(len(self.pairs))]
        self.transforms = [(coal.Transform3s(), coal.Transform3s()) for _ in self.pairs]
        self.slots = [[layout.index[_first_symbol(controller.spec, c)] for c in p.channels] for p in self.pairs]
        self.request = _request()
        self.result = coal.DistanceResult()
        self.normals: list[np.ndarray | None] = [None] * len(self.pairs)

    def update(self, controller: Any) -> None:
        if not self.pairs:
            return
        z = controller.z
        if z is not self.z:  # bound to the controller's own array: no copy per tick
            self.z = z
            self._buffer.set_arg(0, memoryview(z))
        self._call()
        result = self.result
        for k, pair in enumerate(self.pairs):
            r1, p1, r2, p2 = self.views[k]
            t1, t2 = self.transforms[k]
            t1.setTransform(r1, p1)
            t2.setTransform(r2, p2)
            result.clear()  # a result keeps the smallest distance it has seen
            coal.distance(pair.shape1.geometry, t1, pair.shape2.geometry, t2, self.request, result)
            a, b = result.getNearestPoint1(), result.getNearestPoint2()
            normal = self._normal(k, result.normal, a, b, p1, p2)
            local1, local2 = (a - p1).dot(r1), (b - p2).dot(r2)  # R^T (a - p)
            if not math.isfinite(local1.sum() + local2.sum() + normal.sum()):
                raise ControllerError(f"collision pair {pair.name} ({pair.shape1!r} and {pair.shape2!r}): coal "
                                      f"gave no witness points at t = {controller.time:.4f} s")
            i_n, i_1, i_2 = self.slots[k]
            z[i_n:i_n + 3] = normal
            z[i_1:i_1 + 3] = local1
            z[i_2:i_2 + 3] = local2

    def _normal(self, k: int, normal: np.ndarray, a: np.ndarray, b: np.ndarray, p1: np.ndarray,
                p2: np.ndarray) -> np.ndarray:
        """coal's normal; where it is not a unit vector (touching shapes): the witness points' direction,
        else the last normal, else the direction between the shapes' centres."""
        if not abs(normal.dot(normal) - 1.0) < 1e-6:  # NaN too
            gap, between = b - a, p2 - p1
            if gap.dot(gap) > 1e-24:
                normal = gap / math.sqrt(gap.dot(gap))
            elif (last := self.normals[k]) is not None:
                return last
            elif between.dot(between) > 1e-24:
                normal = between / math.sqrt(between.dot(between))
            else:
                normal = np.array([0.0, 0.0, 1.0])
        self.normals[k] = normal
        return normal


def _first_symbol(spec: Any, channel_name: str) -> str:
    """The name of the first symbol of an input channel (its place in the state layout)."""
    return spec.inputs[channel_name].symbols[0].name()


def _evaluable(pair: CollisionPair, layout: Any) -> bool:
    """Whether the state holds every symbol of the pair's frames: an initial_value node is in it
    only when a constraint, monitor or output uses it, and so is the pair's distance then."""
    names = set()
    for frame in (pair.frame1, pair.frame2):
        constants = tuple(a for a in frame.aux if a.kind == "constant")
        names |= {s.name() for s in ca.symvar(expand_aux(frame.sx, constants))}
    return names <= set(layout.index)


def _refuse_initial_values_of(pairs: tuple[CollisionPair, ...], spec: Any) -> None:
    from ..solver.formulation import all_aux

    witness = {spec.inputs[c].symbols[k].name() for p in pairs for c in p.channels for k in range(3)}
    for aux in all_aux(spec.rows, spec.monitors, list(spec.outputs.values())):
        if aux.kind == "initial" and witness & {s.name() for s in ca.symvar(expand_aux(aux.definition.sx,
                                                                                       aux.definition.aux))}:
            raise SpecError("initial_value of a collision distance is not supported: initial values are frozen "
                            "before the witness points of the tick are computed")
