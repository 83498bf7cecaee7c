"""How well a fit pins its keys down: identifiability, standard errors, correlations, 95 % intervals.

* Identifiability: the singular values of the Jacobian in relative units (columns ``dr/d ln k``).
  A singular value below :data:`RANK_TOL` times the largest means that a combination of the keys
  leaves every residual unchanged: the data identify only the products ``prod k_i^c_i`` with ``c``
  orthogonal to the null direction (the flow's ``mu A`` is such a product).
* Standard errors: ``cov = s^2 (J^T J)^-1`` (the Jacobian of the residuals at the optimum, each
  residual in its measurement's standard errors) with ``s^2 = max(1, chi^2 / dof)``: never below
  what the stated deviations imply, larger where the firings scatter more.
* 95 % intervals (:mod:`tpk_opt.calibration.assessment`): the misfit may rise by
  ``max(z^2, t^2 chi^2 / dof)`` (``z`` the normal quantile, ``t`` Student's at ``dof``), the wider of
  the stated deviations' interval and the residual scatter's. The Fisher interval
  ``k +- sqrt(rise C_kk)`` (``C = (J^T J)^-1``) where the model is linear enough, checked at its
  ends: along the linearised profile the misfit must rise by ``rise`` within :data:`LINEARITY_TOL`.
  Where it does not, the end is the profile likelihood's: the value of the key at which the misfit,
  minimised over the other keys, has risen by ``rise``.
* The misfit's tail ``P(chi2_dof >= chi^2)`` (:func:`chi2_sf`) says whether the firings scatter
  far beyond their deviations.
"""
import functools
import math

import numpy as np

#: Singular value ratio below which the data do not identify a combination of the keys [-].
RANK_TOL = 1e-6
#: Largest relative departure of the misfit's rise at a Fisher interval's end from the linear
#: model's ``t^2 s^2`` that still counts as linear [-].
LINEARITY_TOL = 0.1


def _betacf(a, b, x):
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny, c, d = 1e-300, 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        for num in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                    -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < 1e-15:
            break
    return h


def regularized_beta(a, b, x):
    """The regularized incomplete beta function ``I_x(a, b)`` [-]."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def student_t_cdf(t, dof):
    """Student's t distribution function with ``dof`` degrees of freedom [-]."""
    # I_x(dof/2, 1/2) at x = dof/(dof+t^2), written as 1 - I_y(1/2, dof/2) at y = t^2/(dof+t^2): exact
    # near t = 0, where x rounds to 1
    tail = 0.5 * (1.0 - regularized_beta(0.5, dof / 2.0, t * t / (dof + t * t)))
    return 1.0 - tail if t >= 0 else tail


@functools.lru_cache(maxsize=256)
def student_t_quantile(q, dof):
    """The ``q`` quantile of Student's t (bisection on :func:`student_t_cdf`, to 1e-12)."""
    lo, hi = -1e4, 1e4
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if student_t_cdf(mid, dof) < q else (lo, mid)
        if hi - lo < 1e-12:
            break
    return 0.5 * (lo + hi)


def regularized_gamma_q(a, x):
    """The regularized upper incomplete gamma function ``Q(a, x) = Gamma(a, x) / Gamma(a)`` [-]
    (series below ``a + 1``, a continued fraction above)."""
    if x <= 0.0:
        return 1.0
    front = -x + a * math.log(x) - math.lgamma(a)
    if x < a + 1.0:
        term = total = 1.0 / a
        n = a
        for _ in range(10000):
            n += 1.0
            term *= x / n
            total += term
            if abs(term) < abs(total) * 1e-16:
                break
        return max(0.0, 1.0 - total * math.exp(front))
    tiny = 1e-300
    b = x + 1.0 - a
    c, d = 1.0 / tiny, 1.0 / b
    h = d
    for i in range(1, 10000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = b + an / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        if abs(d * c - 1.0) < 1e-16:
            break
    return math.exp(front) * h


def chi2_sf(x, dof):
    """``P(chi2 >= x)`` for the chi-squared distribution of ``dof`` degrees of freedom [-]."""
    return regularized_gamma_q(dof / 2.0, x / 2.0)


def normal_quantile(q):
    """The standard normal's ``q`` quantile."""
    from statistics import NormalDist

    return NormalDist().inv_cdf(q)


def variance_shares(jacobian, shape, sources):
    """Per key (column of ``shape = (J^T J)^-1``), the share of its variance each kind of deviation
    carries: ``{source: share}``, summing to 1. A residual's share is ``(J C e_k)_r^2 / C_kk``, its
    part in the key's estimate (the estimate moves by ``(J C e_k)_r`` per unit of that residual)."""
    out = []
    for k in range(shape.shape[0]):
        u = (jacobian @ shape[:, k]) ** 2
        total = float(u.sum()) or 1.0
        shares = {}
        for source, w in zip(sources, u):
            shares[source] = shares.get(source, 0.0) + float(w) / total
        out.append({s: v for s, v in shares.items() if v > 0})
    return out


def null_direction(jacobian, scales):
    """The unidentified combination, or None: the right singular vector of ``J diag(scales)`` whose
    singular value is below :data:`RANK_TOL` times the largest.

    ``scales`` are the keys' typical changes: their values, or a tenth of the search range for a key
    near zero (whose relative change means nothing). Returns ``(direction, ratio)``: the change of the
    keys in units of their scales, of unit norm (None when identified), and the singular value ratio.
    """
    rel = jacobian * np.asarray(scales, float)
    if rel.shape[0] == 0 or not np.any(rel):
        return np.ones(rel.shape[1]) / math.sqrt(rel.shape[1]), 0.0
    _, sv, vt = np.linalg.svd(rel, full_matrices=False)
    if len(sv) < rel.shape[1]:  # fewer residuals than keys
        return vt[-1], 0.0
    ratio = float(sv[-1] / sv[0])
    return (vt[-1], ratio) if ratio < RANK_TOL else (None, ratio)


def key_scales(values, bounds):
    """The typical change of each key: its value, or a tenth of its search range if that is larger."""
    return np.array([max(abs(v), (hi - lo) / 10) for v, (lo, hi) in zip(values, bounds)])


def describe_null(keys, direction, values, scales):
    """One line: which change of the keys the data cannot see, and what they do identify."""
    d = direction / np.max(np.abs(direction))
    moves = []
    for k, c, v, sc in zip(keys, d, values, scales):
        if abs(c) <= 1e-3:
            continue
        if sc == abs(v):
            moves.append(f"{k} x (1 {'+' if c >= 0 else '-'} {abs(c):.3g} e)")
        else:  # a key near zero: an absolute change
            moves.append(f"{k} {'+' if c >= 0 else '-'} {abs(c) * sc:.3g} e")
    text = f"the data cannot tell {' with '.join(moves)} (any small e) from the fit"
    relative = [abs(v) == sc for v, sc in zip(values, scales)]
    if len(keys) == 2 and all(abs(c) > 1e-3 for c in d) and all(relative):
        exponent = -d[0] / d[1]  # k0 * k1^x is constant along the direction
        text += f"; they identify only {keys[0]} * {keys[1]}^{exponent:.3g}"
    elif len(moves) == 1:
        text += "; the firings do not depend on it"
    return text


def identified_power(keys, direction, values, scales):
    """``(name, exponents)`` of the product ``k0 * k1^x`` two keys' data identify (constant along the
    null ``direction``), or None where it is not such a product (more keys, or a key near 0, whose
    relative change means nothing)."""
    d = direction / np.max(np.abs(direction))
    if len(keys) != 2 or not all(abs(c) > 1e-3 for c in d) or not all(abs(v) == sc for v, sc in zip(values, scales)):
        return None
    exponent = float(-d[0] / d[1])
    return f"{keys[0]} * {keys[1]}^{exponent:.3g}", (1.0, exponent)


def combination_shape(jacobian, values, exponents):
    """``(C_ln, rank)``: the variance of ``ln prod k_i^e_i`` per unit residual variance (the
    pseudo-inverse of the information in logarithms, its null direction dropped), and the rank used."""
    rel = jacobian * np.asarray(values, float)
    _, sv, vt = np.linalg.svd(rel, full_matrices=False)
    keep = sv > RANK_TOL * sv[0]
    g = np.asarray(exponents, float)
    proj = vt[keep] @ g
    return float(np.sum((proj / sv[keep]) ** 2)), int(np.sum(keep))


def covariance(jacobian, cost, dof):
    """``s^2 (J^T J)^-1`` with ``s^2 = cost / dof``; None without degrees of freedom."""
    if dof <= 0:
        return None
    return cost / dof * np.linalg.inv(jacobian.T @ jacobian)


def correlation(cov):
    """The correlation matrix of a covariance."""
    se = np.sqrt(np.diag(cov))
    return cov / np.outer(se, se)


def fisher_intervals(values, cov, dof, level=0.95):
    """``[(lo, hi)]`` of ``k +- t s.e.`` and the t quantile used (the normal's for ``dof = inf``)."""
    if math.isinf(dof):
        from statistics import NormalDist

        t = NormalDist().inv_cdf(0.5 + level / 2)
    else:
        t = student_t_quantile(0.5 + level / 2, dof)
    se = np.sqrt(np.diag(cov))
    return [(v - t * s, v + t * s) for v, s in zip(values, se)], t
