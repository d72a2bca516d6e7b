"""Grasp analysis: force closure, the attainable wrench set and what losing a tug costs.

B has shape (3, N), rows [Fx (N), Fy (N), Mz (N m)] in the barge body frame; column i is tug i's unit push.
Thrusts satisfy 0 <= u_i <= u_max_i (N). A mask is an (N,) bool array, True = tug available; a masked-out tug
behaves as u_max_i = 0.

The attainable set Z = B [0, u_max]^N is a zonotope. Every facet of a full-dimensional 3-D zonotope is spanned by
two non-parallel generators, so its facet normals are among +-(b_j x b_k)/|b_j x b_k| and its support function is
closed form, h(n) = sum_i u_max_i max(0, n . b_i). Any unit n gives a valid inequality n . w <= h(n), so a
superset of normals describes Z exactly; that is what lets single-tug losses reuse the intact normals.

Geometry is computed in scaled coordinates diag(1, 1, 1/L) (L in m) so that the tolerances compare forces
with moments per metre; results reported in physical units do not depend on L.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .ops import Num

__all__ = [
    "UTILIZATION_CAP",
    "AttainableSet",
    "AttainableStack",
    "CapabilityCurve",
    "ConsequenceAnalysis",
    "Facets",
    "capability_curve",
    "closure_margin",
    "consequence_analysis",
    "force_closure",
    "loss_limits",
    "wrench_bound",
]

_PAR = 1e-9  # sin(angle) at or below which two columns count as parallel
_FLAT = 1e-9  # relative out-of-plane (out-of-span) component at or below which it counts as zero
_SNAP = 1e-12  # |n . b| / |b| below which a column counts as lying in the facet plane (makes h exactly 0)
_CLOSURE_TOL = 1e-9
_SUPPORT_BLOCK = 1 << 18  # elements of one block of supports (2 MB)
UTILIZATION_CAP = 100.0  # |w| / capability is capped here (a margin 1 - utilization >= -99, not -inf)
_RANK_GUARD = 1e-12  # Gram eigenvalue ratio under which a loss is re-solved exactly (possibly flat remainder)


# ----------------------------------------------------------------------------------------------------------
# internals


@lru_cache(maxsize=256)
def _pairs(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pair indices j < k of m columns, and flat indices into a C-ordered (3, m) array that give, for every
    pair, the rolled rows (1, 2, 0) and (2, 0, 1) of columns j and k (for the cross products)."""
    j, k = np.triu_indices(m, 1)
    r1, r2 = np.array([1, 2, 0])[:, None] * m, np.array([2, 0, 1])[:, None] * m
    out = (j, k, np.stack((r1 + j, r2 + j)), np.stack((r1 + k, r2 + k)))
    for a in out:
        a.flags.writeable = False
    return out


@lru_cache(maxsize=32)
def _directions(step_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Headings (deg) and the unit physical directions: the headings' [cos, sin, 0], then [0,0,1], [0,0,-1]."""
    if not step_deg > 0.0:
        raise ValueError("step_deg must be > 0")
    h = np.arange(0.0, 360.0 - 1e-9, step_deg)
    r = np.deg2rad(h)
    d = np.zeros((h.size + 2, 3))
    d[: h.size, 0] = np.cos(r)
    d[: h.size, 1] = np.sin(r)
    d[h.size, 2] = 1.0
    d[h.size + 1, 2] = -1.0
    h.flags.writeable = False
    d.flags.writeable = False
    return h, d


def _as_B(B: ArrayLike) -> np.ndarray:
    B = np.asarray(B, dtype=float)
    if B.ndim != 2 or B.shape[0] != 3:
        raise ValueError(f"B must have shape (3, N), got {B.shape}")
    if not np.all(np.isfinite(B)):
        raise ValueError("B must be finite")
    return B


def _as_u(u_max: ArrayLike, n: int, mask: ArrayLike | None = None) -> np.ndarray:
    u = np.asarray(u_max, dtype=float)
    u = np.full(n, float(u)) if u.ndim == 0 else np.array(u)
    if u.shape != (n,):
        raise ValueError(f"u_max must be a float or have shape ({n},), got {u.shape}")
    if not (np.isfinite(u).all() and (u >= 0.0).all()):
        raise ValueError("u_max must be finite and >= 0")
    if mask is not None:
        mk = np.asarray(mask, dtype=bool)
        if mk.shape != (n,):
            raise ValueError(f"mask must have shape ({n},), got {mk.shape}")
        u[~mk] = 0.0
    return u


def _default_length(B: np.ndarray) -> float:
    """max |B[2]| (m), or 1 when every lever arm is below 1 nm: moments that small are rounding noise, and
    scaling by them would blow the noise up to a spurious third dimension."""
    L = float(np.max(np.abs(B[2]))) if B.shape[1] else 0.0
    return L if L > 1e-9 else 1.0


def _half_normals(Bs: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
    """Unit cross products of the non-parallel column pairs of Bs (one sign), (K, 3); the index of the
    best-conditioned pair (-1 if none); the column norms."""
    cn = np.sqrt(np.einsum("ij,ij->j", Bs, Bs))
    j, k, ia, ib = _pairs(Bs.shape[1])
    f = Bs.ravel()
    c = (f[ia[0]] * f[ib[1]] - f[ia[1]] * f[ib[0]]).T  # (K, 3): b_j x b_k
    nc = np.sqrt(np.einsum("ij,ij->i", c, c))
    rel = nc / np.maximum(cn[j] * cn[k], np.finfo(float).tiny)
    keep = rel > _PAR
    if keep.all():
        return c / nc[:, None], int(np.argmax(rel)) if rel.size else -1, cn
    if not keep.any():
        return np.zeros((0, 3)), -1, cn
    rel = rel[keep]
    return c[keep] / nc[keep, None], int(np.argmax(rel)), cn


def _is_solid(P: np.ndarray, best: int, cn: np.ndarray) -> bool:
    """True iff the columns are not all in the plane of the best-conditioned pair (rank 3)."""
    if best < 0:
        return False
    off = np.abs(P[best]) / np.where(cn > 0.0, cn, np.inf)
    return bool(np.max(off, initial=0.0) > _FLAT)


def _scaled_min_support(B: ArrayLike, length: float | None) -> float:
    """min over facet normals of the unit-thrust support in scaled coordinates; -1.0 when rank < 3."""
    B = _as_B(B)
    L = _default_length(B) if length is None else float(length)
    if not L > 0.0:
        raise ValueError("length must be > 0")
    Bs = B * np.array([[1.0], [1.0], [1.0 / L]])
    n, best, cn = _half_normals(Bs)
    if best < 0:
        return -1.0
    sp = n @ Bs.sum(axis=1)
    # The (K, N) supports in blocks of rows (K = N (N - 1) / 2 normals: 4 GB at once for 1000 tugs), of equal
    # sizes, never a single row (NumPy takes a one-row product to BLAS's gemv, whose rounding differs).
    K = n.shape[0]
    blocks = -(-K * Bs.shape[1] // _SUPPORT_BLOCK)
    blocks = max(1, min(blocks, K // 2))
    lo, solid = np.inf, False
    q, extra = divmod(K, blocks)
    for i in range(blocks):
        a = i * q + min(i, extra)
        b = a + q + (i < extra)
        P = n[a:b] @ Bs
        np.abs(P, out=P)  # h(+-n) = (sum |p| +- sum p) / 2
        if a <= best < b:
            solid = _is_solid(P, best - a, cn)
        sa, s = P.sum(axis=1), sp[a:b]
        lo = min(lo, (sa + s).min(), (sa - s).min())
    return float(0.5 * lo) if solid else -1.0


# ----------------------------------------------------------------------------------------------------------
# closure and bounds


def force_closure(B: ArrayLike, tol: float = _CLOSURE_TOL) -> bool:
    """True iff the columns of B (3, N) positively span R^3 (rank 3 and some u > 0 with B u = 0).

    Decided on the zonotope B [0, 1]^N in scaled coordinates diag(1, 1, 1/L), L = max |B[2]| (m) (1 if that
    is below 1e-9): closure iff every facet's offset from the origin exceeds tol.
    """
    return _scaled_min_support(B, None) > tol


def closure_margin(B: ArrayLike, length: float | None = None) -> float:
    """How far a layout is from losing force closure (dimensionless per unit thrust); 0 without closure.

    The inradius about the origin of the unit-thrust set diag(1, 1, 1/L) B [0, 1]^N: every wrench with
    ||(Fx, Fy, Mz / L)|| <= margin * u is attainable when every tug can give thrust u (N). L = `length` (m),
    default max_i |B[2, i]| (or 1 if that is below 1e-9, i.e. no lever arm at all).
    """
    m = _scaled_min_support(B, length)
    return m if m > _CLOSURE_TOL else 0.0


def wrench_bound(B: ArrayLike, u_max: ArrayLike) -> float:
    """The paper's eq (6) bound on |u_net|: min over column pairs (j, k) with B_j x B_k != 0 of
    sum_i u_max_i max(0, n_jk . B_i), n_jk the unit cross product (both orders, so both signs).

    Conservative and in mixed units: the normals mix N with N m, and the true attainable set
    (see AttainableSet) is much larger in some directions. 0 when the columns span less than R^3.
    """
    B = _as_B(B)
    u = _as_u(u_max, B.shape[1])
    n, best, cn = _half_normals(B)
    P = n @ B
    if not _is_solid(P, best, cn):
        return 0.0
    hp = np.maximum(P, 0.0) @ u
    hm = np.maximum(-P, 0.0) @ u
    return float(min(hp.min(), hm.min()))


# ----------------------------------------------------------------------------------------------------------
# the attainable set


class AttainableSet:
    """The exact attainable wrench set Z = B [0, u_max]^N (a zonotope) in the body frame.

    `normals` (K, 3) are unit vectors in physical coordinates (mixed N / N m) and `offsets` (K,) their
    support values, so that Z = {w : normals @ w <= offsets}. When the available columns span less than
    R^3 the set is flat: the normals then include +-the directions normal to its span with offset 0, closure
    is False, and max_along / scale_limit return 0 for any direction whose component out of the span exceeds
    1e-9 of its length (in scaled coordinates); directions within the span are treated exactly.
    """

    def __init__(self, B: ArrayLike, u_max: ArrayLike, mask: ArrayLike | None = None) -> None:
        B = np.array(_as_B(B))  # a private copy: it is frozen below
        u = _as_u(u_max, B.shape[1], mask)
        active = u > 0.0
        L = _default_length(B[:, active])
        s = np.array([1.0, 1.0, 1.0 / L])
        Bs = B * s[:, None]
        Ba = Bs[:, active]
        n, best, cn = _half_normals(Ba)
        Pa = n @ Ba
        if _is_solid(Pa, best, cn):
            rank, comp = 3, np.zeros((3, 0))
        elif best >= 0:
            # Flat: the in-plane edge normals p x b_i are not cross products of column pairs.
            rank, p = 2, n[best]
            e = np.cross(p, Ba.T)
            ne = np.sqrt(np.einsum("ij,ij->i", e, e))
            n, comp = e[ne > 0.0] / ne[ne > 0.0, None], p[:, None]
        elif np.any(cn > 0.0):
            rank, e = 1, Ba[:, int(np.argmax(cn))]
            n = (e / np.sqrt(e @ e))[None, :]
            comp = np.linalg.svd(n.T)[0][:, 1:]
        else:
            rank, n, comp = 0, np.zeros((0, 3)), np.eye(3)
        P = n @ Bs
        P[np.abs(P) <= _SNAP * np.sqrt(np.einsum("ij,ij->j", Bs, Bs))] = 0.0
        q = np.maximum(P, 0.0)  # max(0, n . b_i) for +n
        qm = q - P  # max(0, -n . b_i), exactly
        h = np.concatenate((q @ u, qm @ u))
        a = active.astype(float)
        h1 = np.concatenate((q @ a, qm @ a))

        self.B = B
        self.u_max = u
        self.active = active
        self.rank = rank
        self.length = L
        self.closure = bool(rank == 3 and h1.size and h1.min() > _CLOSURE_TOL)
        self._s = s
        self._nin = np.vstack((n, -n))  # in-span unit normals, scaled coordinates
        self._hin = h  # their support values (scaled coordinates)
        self._h1 = h1  # their unit-thrust support values over the available tugs
        self._q, self._qm = q, qm  # per-tug shares of the offsets, for loss analysis
        self._comp = comp  # orthonormal basis of the complement of the span, scaled coordinates (3, 3 - rank)
        self._normals: np.ndarray | None = None
        self._offsets: np.ndarray | None = None
        for x in (B, u, active, self._nin, h, h1, q, qm, comp):
            x.flags.writeable = False

    def _physical(self) -> tuple[np.ndarray, np.ndarray]:
        """(normals, offsets), computed on first use."""
        if self._normals is None or self._offsets is None:
            # n_s . (S w) <= h_s  <=>  (S n_s) . w <= h_s, with S = diag(1, 1, 1/L).
            ns = np.vstack((self._nin, self._comp.T, -self._comp.T)) * self._s
            hs = np.concatenate((self._hin, np.zeros(2 * self._comp.shape[1])))
            k = np.sqrt(np.einsum("ij,ij->i", ns, ns))
            self._normals, self._offsets = ns / k[:, None], hs / k
            self._normals.flags.writeable = False
            self._offsets.flags.writeable = False
        return self._normals, self._offsets

    @property
    def normals(self) -> np.ndarray:
        """Unit facet normals (K, 3) in physical coordinates (a superset of the facets; duplicates possible)."""
        return self._physical()[0]

    @property
    def offsets(self) -> np.ndarray:
        """Support values h(n) (K,) of `normals`: n . w <= h for every attainable w (units of n . w)."""
        return self._physical()[1]

    def support(self, d: ArrayLike) -> Num:
        """h(d) = sum_i u_max_i max(0, d . b_i) for a direction (3,) -> float, or directions (k, 3) -> (k,)."""
        d = np.asarray(d, dtype=float)
        h = np.maximum(d @ self.B, 0.0) @ self.u_max
        return float(h) if d.ndim == 1 else h

    def _limit(self, W: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        """Scale limits of physical wrenches W (k, 3); h (..., K) replaces the in-span offsets (broadcast)."""
        Ws = W * self._s
        nrm = np.sqrt(np.einsum("ij,ij->i", Ws, Ws))
        out = None
        if self._comp.shape[1]:
            c = Ws @ self._comp
            out = np.sqrt(np.einsum("ij,ij->i", c, c)) > _FLAT * nrm
            Ws = Ws - c @ self._comp.T
        nd = Ws @ self._nin.T
        # Faces nearly parallel to the ray cannot bind; skipping them avoids 0/0 on faces through the origin.
        valid = nd > 1e-12 * nrm[:, None]
        hh = self._hin if h is None else h[..., None, :]
        if nd.shape[1]:
            r = np.where(valid, hh / np.where(valid, nd, 1.0), np.inf).min(axis=-1)
        else:
            r = np.full(np.broadcast_shapes(hh.shape[:-1], (W.shape[0],)), np.inf)
        if out is not None:
            r[..., out] = 0.0
        return r

    def max_along(self, d: ArrayLike) -> Num:
        """Largest s >= 0 with s * d in Z, for d (3,) -> float or (k, 3) -> (k,); inf for d = 0.

        With unit d this is the largest attainable wrench magnitude in that direction (N or N m).
        """
        d = np.asarray(d, dtype=float)
        r = self._limit(np.atleast_2d(d))
        return float(r[0]) if d.ndim == 1 else r

    def scale_limit(self, W: ArrayLike) -> np.ndarray:
        """For wrenches W (k, 3) (or one, (3,)), the largest s with s * w in Z, shape W.shape[:-1];
        inf for w = 0. w is attainable iff scale_limit(w) >= 1."""
        W = np.asarray(W, dtype=float)
        return self._limit(np.atleast_2d(W)).reshape(W.shape[:-1])

    def contains(self, w: ArrayLike, margin: float = 0.0) -> bool | np.ndarray:
        """w attainable with relative margin in [0, 1): scale_limit(w) >= 1 / (1 - margin), up to 1e-12
        relative so that boundary wrenches count. Returns bool for one wrench (3,), ndarray for (k, 3)."""
        if not 0.0 <= margin < 1.0:
            raise ValueError("margin must be in [0, 1)")
        w = np.asarray(w, dtype=float)
        ok = self._limit(np.atleast_2d(w)) >= (1.0 - 1e-12) / (1.0 - margin)
        return bool(ok[0]) if w.ndim == 1 else ok


    def utilization(self, W: ArrayLike) -> np.ndarray:
        """|w| over the capability along w (1 / scale_limit), capped at UTILIZATION_CAP: 0 for w = 0, > 1 for
        an unattainable w. W (k, 3) -> (k,), one (3,) -> float array of shape ()."""
        s = self.scale_limit(W)
        with np.errstate(divide="ignore"):
            return np.minimum(np.where(np.isinf(s), 0.0, 1.0 / s), UTILIZATION_CAP)

    def facets(self) -> Facets:
        """The set's inequalities in its scaled coordinates, duplicate normals merged (the tighter offset
        kept): what `AttainableStack` needs to evaluate many sets at once."""
        n, h = np.asarray(self._nin), np.asarray(self._hin)
        if n.shape[0]:
            _, first = np.unique(np.round(n, 12), axis=0, return_index=True)
            first = np.sort(first)
            # Duplicates have the same support value up to rounding; keep the smallest (the tighter) one.
            keep, hk = [], []
            for i in first:
                same = np.all(np.abs(n - n[i]) <= 1e-12, axis=1)
                keep.append(i)
                hk.append(float(h[same].min()))
            n, h = n[keep], np.array(hk)
        return Facets(np.asarray(self._s), n, h, np.asarray(self._comp), bool(self.closure))


class Facets(NamedTuple):
    """An attainable set's inequalities in scaled coordinates S w, S = diag(scale): in-span unit normals
    (K, 3) with their offsets (K,), an orthonormal basis (3, c) of the complement of the span (c = 3 - rank),
    and closure."""

    scale: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    complement: np.ndarray
    closure: bool


class AttainableStack:
    """R attainable sets side by side (one per run of a batch, engine.batch), each replaceable, evaluated at one
    wrench per set at once: `utilization` is `AttainableSet.utilization` with the batch on the last axis.

    Sets are held as their `Facets`, zero-padded to the largest facet count (a zero row never binds)."""

    def __init__(self, R: int) -> None:
        self.R = int(R)
        self.scale = np.ones((3, R))
        self._q = np.zeros((3, 1, R))   # facet normals over their (positive) offsets
        self._z = np.zeros((3, 0, R))   # facet normals with offset 0 (closure lost)
        self._c = np.zeros((3, 3, R))   # complement basis of a flat set's span
        self._any_comp = False
        self.closure = np.ones(R, dtype=bool)

    def set(self, j: int, f: Facets) -> None:
        """Set j becomes the one `f` describes."""
        self.scale[:, j] = f.scale
        n, h = f.normals, f.offsets
        zero = h <= 1e-12 * max(float(h.max(initial=0.0)), 1e-300)
        for name, a in (("_q", (n[~zero] / h[~zero, None]).T), ("_z", n[zero].T)):
            arr = getattr(self, name)
            if a.shape[1] > arr.shape[1]:  # grow the padding
                arr = np.concatenate([arr, np.zeros((3, a.shape[1] - arr.shape[1], self.R))], axis=1)
                setattr(self, name, arr)
            arr[:, :, j] = 0.0
            arr[:, : a.shape[1], j] = a
        self._c[:, :, j] = 0.0
        if f.complement.shape[1]:
            self._c[:, : f.complement.shape[1], j] = f.complement
            self._any_comp = True
        self.closure[j] = f.closure

    def utilization(self, W: np.ndarray) -> np.ndarray:
        """W (3, R), one wrench per set: |w| / capability along w per set (R,), capped at UTILIZATION_CAP."""
        Ws = W * self.scale
        nrm = np.sqrt(Ws[0] * Ws[0] + Ws[1] * Ws[1] + Ws[2] * Ws[2])
        outside = None
        if self._any_comp:
            fc = self._c
            c = np.array([fc[0, i] * Ws[0] + fc[1, i] * Ws[1] + fc[2, i] * Ws[2] for i in range(3)])
            outside = np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) > _FLAT * nrm
            Ws = Ws - np.array([fc[j, 0] * c[0] + fc[j, 1] * c[1] + fc[j, 2] * c[2] for j in range(3)])
        q = self._q
        util = np.maximum((q[0] * Ws[0] + q[1] * Ws[1] + q[2] * Ws[2]).max(axis=0), 0.0)  # max_k n_k.w / h_k
        if self._z.shape[1]:
            z = self._z
            hit = ((z[0] * Ws[0] + z[1] * Ws[1] + z[2] * Ws[2]) > 1e-12 * nrm).any(axis=0)
            util = np.where(hit, UTILIZATION_CAP, util)
        if outside is not None:
            util = np.where(outside, UTILIZATION_CAP, util)
        return np.minimum(util, UTILIZATION_CAP)


# ----------------------------------------------------------------------------------------------------------
# capability curves and tug-loss consequences


@dataclass(frozen=True, eq=False)
class CapabilityCurve:
    """What the swarm can do: per body-frame heading the largest force (N) at zero net moment, and the
    largest pure moments (N m, both >= 0) each way."""

    headings_deg: np.ndarray
    force: np.ndarray
    moment_pos: float
    moment_neg: float
    closure: bool

    def min_force(self) -> float:
        """The smallest force (N) over the headings."""
        return float(np.min(self.force)) if self.force.size else 0.0

    def as_dict(self) -> dict:
        """Plain lists / floats / bool (JSON-ready)."""
        return {
            "headings_deg": [float(x) for x in self.headings_deg],
            "force": [float(x) for x in self.force],
            "moment_pos": float(self.moment_pos),
            "moment_neg": float(self.moment_neg),
            "closure": bool(self.closure),
            "min_force": self.min_force(),
        }


def _curve(headings: np.ndarray, s: np.ndarray, closure: bool) -> CapabilityCurve:
    f = np.array(s[: headings.size])
    f.flags.writeable = False
    return CapabilityCurve(headings, f, float(s[-2]), float(s[-1]), bool(closure))


def capability_curve(B: ArrayLike, u_max: ArrayLike, mask: ArrayLike | None = None,
                     step_deg: float = 10.0) -> CapabilityCurve:
    """The capability curve of B (3, N) with thrust limits u_max (N) and an optional availability mask;
    headings 0, step_deg, ... < 360 (deg, body frame)."""
    h, d = _directions(float(step_deg))
    z = AttainableSet(B, u_max, mask)
    return _curve(h, z._limit(d), z.closure)


@dataclass(frozen=True, eq=False)
class ConsequenceAnalysis:
    """The intact capability curve and, for each available tug i, the curve with tug i lost.

    `worst` is the loss with the smallest min_force() (ties within 1e-9 relative broken by the smaller sum of
    force, then the smaller index), None when no tug is available; `redundant` is True iff there is at least
    one available tug and every single loss keeps force closure.
    """

    intact: CapabilityCurve
    losses: dict[int, CapabilityCurve]
    worst: int | None
    redundant: bool

    def as_dict(self) -> dict:
        """Plain dicts / lists / floats (JSON-ready; loss keys are the tug indices as strings)."""
        return {
            "intact": self.intact.as_dict(),
            "losses": {str(i): c.as_dict() for i, c in self.losses.items()},
            "worst": self.worst,
            "redundant": bool(self.redundant),
        }


def loss_limits(B: ArrayLike, u_max: ArrayLike, W: ArrayLike,
                mask: ArrayLike | None = None) -> tuple[np.ndarray, bool, dict[int, tuple[np.ndarray, bool]]]:
    """Scale limits (`AttainableSet.scale_limit`) of wrench rays W (k, 3) for B (3, N) with thrust limits u_max,
    intact and with each available tug lost in turn: (intact (k,), intact closure, {tug index: (limits (k,),
    closure)}). All losses share the intact facet normals: a loss only subtracts that tug's share from every
    offset (flat remainders, whose in-plane facets are not among them, are re-solved from scratch)."""
    B = _as_B(B)
    N = B.shape[1]
    avail = np.ones(N, bool) if mask is None else np.asarray(mask, dtype=bool)
    if avail.shape != (N,):
        raise ValueError(f"mask must have shape ({N},), got {avail.shape}")
    d = np.atleast_2d(np.asarray(W, dtype=float))
    z = AttainableSet(B, u_max, avail)
    intact = z._limit(d)
    idx = np.flatnonzero(avail)
    losses: dict[int, tuple[np.ndarray, bool]] = {}

    exact = np.zeros(idx.size, bool)
    if z.rank == 3 and idx.size:
        u, act = z.u_max[idx], z.active[idx].astype(float)
        q = np.hstack((z._q[:, idx].T, z._qm[:, idx].T))  # (n, K): tug i's share of every offset
        H = np.maximum(z._hin - q * u[:, None], 0.0)
        closed = (z._h1 - q * act[:, None]).min(axis=1) > _CLOSURE_TOL
        # A flat remainder's in-plane facets are not among the intact normals, so flat (and nearly flat)
        # remainders are re-solved from scratch; a rank test on the Gram matrix of unit columns finds them.
        Bh = B[:, z.active] * z._s[:, None]
        Bh = Bh / np.sqrt(np.einsum("ij,ij->j", Bh, Bh))
        bi = np.zeros((idx.size, 3))
        bi[act > 0.0] = (B[:, idx[act > 0.0]] * z._s[:, None]).T
        bi /= np.maximum(np.linalg.norm(bi, axis=1), np.finfo(float).tiny)[:, None]
        ev = np.linalg.eigvalsh((Bh @ Bh.T)[None] - bi[:, :, None] * bi[:, None, :])
        exact = ev[:, 0] > _RANK_GUARD * ev[:, 2]
        step = max(1, 2_000_000 // (d.shape[0] * H.shape[1]))  # bounds the (chunk, headings, K) temporaries
        S = np.vstack([z._limit(d, H[c : c + step]) for c in range(0, idx.size, step)])
        for r in np.flatnonzero(exact):
            losses[int(idx[r])] = (S[r], bool(closed[r]))
    for r in np.flatnonzero(~exact):
        mk = avail.copy()
        mk[idx[r]] = False
        zi = AttainableSet(B, z.u_max, mk)
        losses[int(idx[r])] = (zi._limit(d), bool(zi.closure))
    return intact, bool(z.closure), {i: losses[i] for i in sorted(losses)}


def consequence_analysis(B: ArrayLike, u_max: ArrayLike, mask: ArrayLike | None = None,
                         step_deg: float = 10.0) -> ConsequenceAnalysis:
    """Capability curves of B (3, N) intact and with each available tug lost in turn (see ConsequenceAnalysis),
    by `loss_limits` over the curve's directions."""
    hd, d = _directions(float(step_deg))
    lim, closure, raw = loss_limits(B, u_max, d, mask)
    intact = _curve(hd, lim, closure)
    losses = {i: _curve(hd, s, c) for i, (s, c) in raw.items()}

    worst = None
    if losses:
        keys = list(losses)
        mf = np.array([losses[i].min_force() for i in keys])
        sf = np.array([float(np.sum(losses[i].force)) for i in keys])
        tied = mf <= mf.min() + 1e-9 * max(1.0, float(mf.max()))
        worst = keys[int(np.argmin(np.where(tied, sf, np.inf)))]
    redundant = bool(losses) and all(c.closure for c in losses.values())
    return ConsequenceAnalysis(intact, losses, worst, redundant)
