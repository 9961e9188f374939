"""Solution verification: numerical uncertainty of a scalar from three systematically refined solutions.

Pure functions, no I/O.  The quantity ``phi`` (a peak value, say) is computed on three discretisations,
mesh and time step refined together, indexed fine to coarse: ``phi1`` (finest, spacing ``h1``), ``phi2``,
``phi3``.  The refinement ratios ``r21 = h2/h1`` and ``r32 = h3/h2`` need not be equal (element counts
are integers); for an effective spacing the caller gives the ratio.  Celik et al. recommend r > 1.3.

Formulas (Celik, Ghia, Roache, Freitas, Coleman & Raad 2008, "Procedure for estimation and reporting of
uncertainty due to discretization in CFD applications", J. Fluids Eng. 130(7) 078001, eqs. 3-10;
Roache 1998, "Verification and Validation in Computational Science and Engineering", Hermosa; ASME V&V
20-2009, section 2-4)::

    e21 = phi2 - phi1,   e32 = phi3 - phi2,   R = e21 / e32                  (convergence ratio)
    s = sign(e32 / e21)
    p = |ln|e32/e21| + q(p)| / ln r21,   q(p) = ln((r21^p - s) / (r32^p - s))  (observed order, Celik eq. 3-5)
    phi_ext = (r21^p phi1 - phi2) / (r21^p - 1)                             (Richardson, Celik eq. 6)
    GCI = Fs |e21 / phi1| / (r21^p - 1),   u = GCI |phi1| = Fs |e21| / (r21^p - 1)   (Celik eq. 10)

How the observed order is solved.  For s = +1, Celik's equation without the outer ``|.|`` is
``e32/e21 = g(p) = r21^p (r32^p - 1) / (r21^p - 1)``, which is what ``phi = phi0 + C h^p`` gives exactly.
``g`` increases strictly from ``g(0+) = ln r32 / ln r21`` to infinity, so a positive order exists iff
``0 < R < ln r21 / ln r32`` and is then unique: it is found by a bracketing root solve (Brent), not by
Celik's fixed-point iteration, whose map can diverge for strongly unequal ratios (for r21 = 1.5,
r32 = 2.5, p = 4 its slope is about -1.07) and whose outer ``|.|`` admits spurious roots.  The root is
the fixed point of Celik's iteration.  With equal ratios the closed form ``p = ln(e32/e21) / ln r`` is
used and the convergence limit is the usual ``R < 1``; with r21 > r32 a sequence with ``R`` somewhat
above 1 still converges (r21 = 2, r32 = 1.5, p = 1 gives R = 1 exactly), and with r21 < r32 one with
``R`` somewhat below 1 does not -- so the monotone/divergent limit is ``ln r21 / ln r32``, which is 1 for
equal ratios (Stern et al. 2001's ``0 < R < 1``).

Classification and the uncertainty reported (``floor = max(noise_floor, rel_floor * max|phi_i|)``; ``u``
is never reported below ``floor``):

``round-off``
    ``|e21| <= floor`` and ``|e32| <= floor``: the three solutions agree to noise; ``u = floor``,
    ``phi_ext = phi1``, no order.
``monotone``
    ``0 < R < ln r21 / ln r32``.  If ``|p - p_formal| / p_formal <= order_band`` (default 0.1, the 10 %
    band in which Roache's observed-order GCI with Fs = 1.25 is used, as formalised by Oberkampf & Roy
    2010, "Verification and Validation in Scientific Computing", sec. 8.6.3), ``Fs = safety_factor``
    (1.25) with the observed ``p`` (Celik 2008).  Otherwise the observed order is not trusted:
    ``Fs = fallback_factor`` (3, Roache's factor for an order that is not confirmed) and
    ``p = min(max(0.5, p_obs), p_formal)`` (Oberkampf & Roy's limiter: never more than the formal order,
    which would shrink the GCI on a superconvergent-looking sequence; never less than 0.5).
    ``phi_ext`` always uses the observed order.  The least-squares variant (Eca & Hoekstra 2014) needs
    more than three solutions and is not implemented.
``oscillatory``
    ``R < 0``.  Richardson extrapolation does not apply.  ``u = fallback_factor * (max - min) / 2``:
    the half-range of the three values (Stern, Wilson, Coleman & Paterson 2001, J. Fluids Eng. 123,
    the oscillatory estimate) times Roache's Fs = 3.  A regular alternation brackets ``phi0`` between
    consecutive solutions, so ``|phi1 - phi0| <= |e21| <= range``, and ``1.5 * range`` bounds that with
    margin.  Also taken when only ``|e21| <= floor`` (R ~ 0: Celik notes that a near-zero difference
    "might be an indication of oscillatory convergence"; the order is then undefined).  The observed
    order is reported (Celik's s = -1 equation) for information only; valid only while ``|R| < 1``
    (the oscillation shrinks).
``divergent``
    ``R >= ln r21 / ln r32`` (or only ``|e32| <= floor``): ``u = fallback_factor * max(|e21|, |e32|)``,
    flagged ``valid = False``: it is not an estimate of anything.

``asymptotic`` (a field of the result) is True only for ``GCI`` (observed order trusted) and the round-off
floor: the two cases in which ``u`` is an *estimate*.  Every other method gives a *bound* (the note says so),
whose effectivity ``u / |error|`` is not established: measured on the references' peaks against exact answers it
ranges from 1.1 to several hundred (docs/physics.md, "Effectivity of u_num").  With ``coarse_bound`` (used by
``crossval.uncertainty``) a sequence whose observed order is above the band is also bounded by the coarse pair
at the formal order, ``Fs |e32| / ((r32^pf - 1) r21^pf)``: a fine difference small by accident no longer makes
``u`` unsafe (measured u / |error| = 0.14 before).

A verdict is pass, fail or undecidable by where ``|error| +- u`` lies against the band: see :func:`judge`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

__all__ = ["NumericalUncertainty", "gci", "spacing_ratios", "judge", "KINDS"]

KINDS = ("monotone", "oscillatory", "divergent", "round-off")

_P_MIN = 0.5  #: lower limit on the order used with the fallback factor (Oberkampf & Roy 2010)
_MIN_RATIO = 1.3  #: Celik et al. 2008: "it is desirable that r be greater than 1.3"


@dataclass(frozen=True)
class NumericalUncertainty:
    """Numerical (discretisation) uncertainty of the finest of three solutions; built by :func:`gci`.

    ``u`` is an absolute uncertainty in the unit of the values, ``u_rel = u / |value|`` the GCI.
    Fields that a kind does not define are NaN (``observed_order`` of a divergent sequence, say).
    """

    value: float  #: phi1, the finest solution
    values: tuple[float, float, float]  #: (phi1, phi2, phi3), fine to coarse
    extrapolated: float  #: Richardson extrapolation with the observed order (monotone); phi1 (round-off)
    observed_order: float  #: p from the three values (NaN when undefined)
    order_used: float  #: p in the GCI denominator (NaN when no GCI formula is used)
    formal_order: float  #: order of the scheme, given by the caller
    ratio_21: float  #: h2 / h1
    ratio_32: float  #: h3 / h2
    convergence_ratio: float  #: R = (phi2 - phi1) / (phi3 - phi2)
    kind: str  #: one of KINDS
    safety_factor: float  #: Fs actually applied
    u: float  #: absolute uncertainty, GCI * |phi1|
    u_rel: float  #: u / |phi1|, the fine-grid GCI
    method: str  #: how u was obtained: "GCI", "GCI fallback[, coarse pair]", "half-range", "largest difference",
    #: "noise floor"
    floor: float  #: the noise floor in force (absolute)
    valid: bool  #: False when u bounds nothing (divergent, growing oscillation)
    note: str = ""  #: why a fallback or flag applies
    #: True only when u is an *estimate* (observed order trusted, "GCI", or round-off); False when it is a bound
    #: from a sequence outside the asymptotic range (fallback, half-range, largest difference), whose effectivity
    #: u / |error| is not established (measured 0.1-900 on the references' peaks, docs/physics.md)
    asymptotic: bool = True

    @property
    def interval(self) -> tuple[float, float]:
        """``(value - u, value + u)``."""
        return self.value - self.u, self.value + self.u

    def line(self) -> str:
        """One line, e.g. ``1.2345e-3 ± 2.1e-7 (GCI, p = 1.98, monotone)``."""
        head = f"{_sci(self.value, 4)} ± {_sci(self.u, 1)}"
        if self.method == "GCI":
            how = f"GCI, p = {self.order_used:.3g}"
        elif self.method.startswith("GCI fallback"):
            how = (f"GCI Fs = {self.safety_factor:g}, p = {self.order_used:.3g} "
                   f"(observed {self.observed_order:.3g}, formal {self.formal_order:g})")
        elif self.method == "half-range":
            how = f"Fs = {self.safety_factor:g} x half-range"
        elif self.method == "largest difference":
            how = f"Fs = {self.safety_factor:g} x largest difference"
        else:
            how = "noise floor"
        return f"{head} ({'NOT VALID, ' if not self.valid else ''}{how}, {self.kind})"

    __str__ = line

    def summary(self) -> str:
        """A few lines in the spirit of Celik et al.'s Table 1."""
        phi1, phi2, phi3 = self.values
        rows = [
            f"phi1, phi2, phi3        {phi1:.10g}, {phi2:.10g}, {phi3:.10g}",
            f"r21, r32                {self.ratio_21:.6g}, {self.ratio_32:.6g}",
            f"R                       {self.convergence_ratio:.6g}  ({self.kind})",
            f"p observed / used / formal  {self.observed_order:.6g} / {self.order_used:.6g} / {self.formal_order:g}",
            f"phi_ext                 {self.extrapolated:.10g}",
            f"Fs                      {self.safety_factor:g}  ({self.method})",
            f"u, GCI                  {self.u:.4g}, {100 * self.u_rel:.4g} %",
            f"valid                   {self.valid}",
        ]
        if self.note:
            rows.append(f"note                    {self.note}")
        return "\n".join([self.line()] + rows)

    def to_dict(self) -> dict:
        """Plain JSON-ready dict; non-finite floats become ``None``."""
        out = asdict(self)
        out["values"] = list(self.values)
        return {k: _jsonable(v) for k, v in out.items()}


def spacing_ratios(h) -> tuple[float, float]:
    """Refinement ratios ``(h2/h1, h3/h2)`` of three spacings ordered fine to coarse.

    Parameters
    ----------
    h : array_like
        Three positive, finite, strictly increasing spacings ``(h1, h2, h3)`` (any one unit; for a
        mesh and step refined together, one effective spacing, e.g. the element length).

    Returns
    -------
    tuple of float
        ``(r21, r32)``, both > 1.
    """
    h = np.asarray(h, dtype=float)
    if h.shape != (3,) or not np.all(np.isfinite(h)) or not np.all(h > 0):
        raise ValueError(f"need three positive finite spacings, got {h!r}")
    if not (h[0] < h[1] < h[2]):
        raise ValueError(f"spacings must be ordered fine to coarse (strictly increasing), got {h!r}")
    return float(h[1] / h[0]), float(h[2] / h[1])


def gci(values, ratios, formal_order: float, noise_floor: float = 0.0, safety_factor: float = 1.25, *,
        rel_floor: float = 1e-12, order_band: float = 0.1, fallback_factor: float = 3.0,
        coarse_bound: bool = False) -> NumericalUncertainty:
    """Grid convergence index of the finest of three solutions (Celik et al. 2008, Roache 1998).

    See the module docstring for the formulas and for what is done in each kind of convergence.

    Parameters
    ----------
    values : array_like
        ``(phi1, phi2, phi3)``, fine to coarse, finite.
    ratios : array_like
        ``(r21, r32) = (h2/h1, h3/h2)``, each > 1 (see :func:`spacing_ratios`).
    formal_order : float
        Order of accuracy of the discretisation (> 0).
    noise_floor : float, optional
        Absolute level below which a difference between solutions is noise (solver tolerance,
        event-detection jitter ...), in the unit of ``values``.
    safety_factor : float, optional
        Fs when the observed order is within ``order_band`` of the formal one (Roache: 1.25).
    rel_floor : float, optional
        Relative noise floor, times ``max|phi_i|``; the larger of the two floors is used.
    order_band : float, optional
        Largest ``|p_obs - p_formal| / p_formal`` for which the observed order is trusted.
    fallback_factor : float, optional
        Fs otherwise, and for the oscillatory and divergent bounds (Roache: 3).
    coarse_bound : bool, optional
        When the observed order is *above* the band (the fine difference smaller than the formal order allows
        from the coarse one), also bound the fine solution's error by the coarse pair's difference carried to
        the fine level at the formal order, ``Fs |e32| / ((r32^pf - 1) r21^pf)``, and use the larger.  A fine
        difference that is small by accident (two error sources of opposite sign, the peak's phase on the
        sample grid) then does not make u small: measured on the references' peaks, where the plain fallback
        gave u / |error| = 0.14 (docs/physics.md, "Effectivity of u_num").

    Returns
    -------
    NumericalUncertainty
    """
    phi = np.asarray(values, dtype=float)
    r = np.asarray(ratios, dtype=float)
    if phi.shape != (3,) or not np.all(np.isfinite(phi)):
        raise ValueError(f"need three finite values (fine to coarse), got {values!r}")
    if r.shape != (2,) or not np.all(np.isfinite(r)) or not np.all(r > 1):
        raise ValueError(f"need two finite refinement ratios > 1 (h2/h1, h3/h2), got {ratios!r}")
    for name, x, lo in (("formal_order", formal_order, 0.0), ("order_band", order_band, 0.0)):
        if not (math.isfinite(x) and x > lo):
            raise ValueError(f"{name} must be finite and positive, got {x}")
    for name, x in (("noise_floor", noise_floor), ("rel_floor", rel_floor)):
        if not (math.isfinite(x) and x >= 0):
            raise ValueError(f"{name} must be finite and non-negative, got {x}")
    if not (math.isfinite(safety_factor) and 1 <= safety_factor <= fallback_factor and math.isfinite(fallback_factor)):
        raise ValueError(f"need 1 <= safety_factor <= fallback_factor, finite; got {safety_factor}, {fallback_factor}")

    phi1, phi2, phi3 = (float(x) for x in phi)
    r21, r32 = (float(x) for x in r)
    e21, e32 = phi2 - phi1, phi3 - phi2
    floor = max(float(noise_floor), float(rel_floor) * float(np.max(np.abs(phi))))
    R = e21 / e32 if e32 != 0 else (math.copysign(math.inf, e21) if e21 != 0 else math.nan)
    limit = math.log(r21) / math.log(r32)  # monotone iff 0 < R < limit (1 for equal ratios)
    notes = []
    if min(r21, r32) < _MIN_RATIO:
        notes.append(f"refinement ratio below {_MIN_RATIO} (Celik et al. 2008)")
    nan = math.nan

    def result(kind, u, method, fs, valid, p_obs=nan, p_used=nan, ext=nan, note=""):
        if u < floor:
            notes.append("u raised to the noise floor")
            u = floor
        asymptotic = method in ("GCI", "noise floor")
        if not asymptotic:
            notes.append("not in the asymptotic range: u is a bound, not an estimate")
        u_rel = u / abs(phi1) if phi1 != 0 else (math.inf if u > 0 else 0.0)
        return NumericalUncertainty(
            value=phi1, values=(phi1, phi2, phi3), extrapolated=ext, observed_order=p_obs, order_used=p_used,
            formal_order=float(formal_order), ratio_21=r21, ratio_32=r32, convergence_ratio=R, kind=kind,
            safety_factor=fs, u=u, u_rel=u_rel, method=method, floor=floor, valid=valid,
            note="; ".join(([note] if note else []) + notes), asymptotic=asymptotic)

    small21, small32 = abs(e21) <= floor, abs(e32) <= floor
    if small21 and small32:
        return result("round-off", floor, "noise floor", nan, True, ext=phi1)
    if small32 or (not small21 and R >= limit):
        note = "coarse pair agrees within the noise floor, fine pair does not" if small32 else ""
        return result("divergent", fallback_factor * max(abs(e21), abs(e32)), "largest difference",
                      fallback_factor, False, note=note)
    half_range = 0.5 * (max(phi1, phi2, phi3) - min(phi1, phi2, phi3))
    if small21:
        return result("oscillatory", fallback_factor * half_range, "half-range", fallback_factor, True,
                      note="fine pair agrees within the noise floor: order undefined (Celik 2008)")
    if R < 0:
        p_obs = _observed_order(e21, e32, r21, r32, oscillatory=True) if abs(R) < 1 else nan
        return result("oscillatory", fallback_factor * half_range, "half-range", fallback_factor, abs(R) < 1,
                      p_obs=p_obs, note="" if abs(R) < 1 else "oscillation grows with refinement")

    p_obs = _observed_order(e21, e32, r21, r32, oscillatory=False)
    ext = phi1 - e21 / math.expm1(p_obs * math.log(r21))  # = (r21^p phi1 - phi2) / (r21^p - 1)
    if abs(p_obs - formal_order) <= order_band * formal_order:
        fs, p_used, method, note = safety_factor, p_obs, "GCI", ""
    else:
        fs, p_used, method = fallback_factor, min(max(_P_MIN, p_obs), float(formal_order)), "GCI fallback"
        note = (f"observed order {p_obs:.4g} outside {100 * order_band:g} % of the formal {formal_order:g}: "
                f"Fs = {fallback_factor:g}, p = {p_used:.4g}")
    u = fs * abs(e21) / math.expm1(p_used * math.log(r21))
    if coarse_bound and p_obs > (1 + order_band) * formal_order:
        pf = float(formal_order)
        from_coarse = fs * abs(e32) / (math.expm1(pf * math.log(r32)) * math.exp(pf * math.log(r21)))
        if from_coarse > u:
            u, method = from_coarse, "GCI fallback, coarse pair"
            note += f"; bounded by the coarse pair at the formal order (fine pair {abs(e21):.3g} looks superconvergent)"
    return result("monotone", u, method, fs, True, p_obs=p_obs, p_used=p_used, ext=ext, note=note)


def judge(deviation: float, band: float, uncertainty=None) -> str:
    """Verdict of a deviation against an allowed band, given the reference's expanded uncertainty.

    The rule (the reference is known only to within ``U``, so the engine's true deviation lies in
    ``deviation +- U``): **pass** when ``deviation + U <= band`` (within the band wherever the reference
    truly is), **fail** when ``deviation - U > band`` (outside it wherever the reference truly is),
    **undecidable** otherwise -- the reference is not accurate enough to judge at that band.  ``U`` is the
    reference's ``u_num``: a grid convergence index, which carries Roache's safety factor (1.25, or 3 where the
    observed order is off the formal one) and is read as an expanded uncertainty of ~95 % coverage (ASME V&V
    20-2009, section 2-4), so it is used as it is, with no further coverage factor.  All three numbers are in
    the channel's unit.

    Parameters
    ----------
    deviation : float
        ``||peak_cmp| - |peak_ref||``, >= 0.
    band : float
        Allowed deviation, >= 0 (``metrics.Tolerance.band``).
    uncertainty : None, float or NumericalUncertainty
        ``U`` of the reference peak. None: not estimated, the verdict is decided on the deviation alone. An
        estimate flagged not valid (divergent) or not finite makes the verdict undecidable.

    Returns
    -------
    str
        ``"pass"``, ``"fail"`` or ``"undecidable"``.
    """
    if not (band >= 0):
        raise ValueError(f"band must be non-negative, got {band}")
    if not (deviation >= 0):
        raise ValueError(f"deviation must be non-negative, got {deviation}")
    if isinstance(uncertainty, NumericalUncertainty):
        if not uncertainty.valid:
            return "undecidable"
        uncertainty = uncertainty.u
    u = 0.0 if uncertainty is None else float(uncertainty)
    if not math.isfinite(u):
        return "undecidable"
    if u < 0:
        raise ValueError(f"uncertainty must be non-negative, got {u}")
    if deviation + u <= band:
        return "pass"
    if deviation - u > band:
        return "fail"
    return "undecidable"


# --------------------------------------------------------------------------------------------- helpers

def _observed_order(e21: float, e32: float, r21: float, r32: float, oscillatory: bool) -> float:
    """Root of Celik's equation ``ln|e32/e21| = ln g(p)``, ``p > 0`` (the caller checks one exists)."""
    target = math.log(abs(e32 / e21))
    a, b = math.log(r21), math.log(r32)
    if r21 == r32:
        return target / a
    if oscillatory:  # g(p) = r21^p (r32^p + 1) / (r21^p + 1), g(0) = 1
        def log_g(p):
            return p * a + np.logaddexp(p * b, 0.0) - np.logaddexp(p * a, 0.0)
    else:  # g(p) = r21^p (r32^p - 1) / (r21^p - 1), g(0+) = ln r32 / ln r21
        def log_g(p):
            if p == 0:
                return math.log(b / a)
            return p * a + _log_expm1(p * b) - _log_expm1(p * a)
    hi = 1.0
    while log_g(hi) < target:
        hi *= 2.0
        if hi > 1e6:
            raise ArithmeticError("observed order out of range")
    return float(brentq(lambda p: log_g(p) - target, 0.0, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps,
                        maxiter=200))


def _log_expm1(x: float) -> float:
    """``ln(e^x - 1)`` for x > 0 without overflow or cancellation."""
    return x + math.log(-math.expm1(-x))


def _sci(x: float, digits: int) -> str:
    """``1.2345e-3`` style: scientific without padded exponent."""
    if not math.isfinite(x):
        return str(x)
    mantissa, exponent = f"{x:.{digits}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    return v
