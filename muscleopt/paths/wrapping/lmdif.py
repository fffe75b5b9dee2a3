"""OpenSim's modified MINPACK ``lmdif`` (OpenSim/Common/Lmdif.cpp, 4.6) for
one residual in one unknown, vectorized over N independent problems.

WrapTorus::findClosestPoint is its only user here: m = n = 1, mode 1
(automatic scaling), forward-difference Jacobian. With one column, the parts
of lmdif that WrapTorus exercises reduce to scalar arithmetic, which we keep
operation for operation so the iterates round as OpenSim's do:

* ``enorm`` of a 1-vector is ``|x|`` (also for NaN, inf, tiny and huge x);
* ``fdjac2``: OpenSim's modification uses the absolute step h = 1e-5, and its
  evaluations are not counted in nfev;
* ``qrfac`` (with pivoting) of the 1x1 Jacobian J: Householder vector 2
  (J != 0), R = -J, column norm |J|; so Q^T f = -f;
* ``lmpar``: the Gauss-Newton step, or, outside the trust region, at most
  10 iterations on the Levenberg-Marquardt parameter, each solving with
  ``qrsolv`` (one Givens rotation);
* ``lmdif``: OpenSim's modification of the initial step bound
  (``|delta| <= 1e-4`` -> ``factor``), the ratio tests, and the termination
  tests (info 1..8) in OpenSim's order. Unsuccessful steps retry the inner loop
  (no new Jacobian); nfev counts the trial evaluations only.

All problems iterate together: a loop over iterations with masks, each
iteration computing on the still-active problems only.
"""
from __future__ import annotations

import numpy as np

MACHEP = 1.2e-16      # Lmdif.cpp's MACHEP
DWARF = 1.0e-38       # Lmdif.cpp's DWARF
FD_STEP = 1e-5        # OpenSim's fdjac2: constant absolute step


def _dmax1(a, b):
    """Lmdif.cpp dmax1: a if a >= b else b (NaN rules included)."""
    return np.where(a >= b, a, b)


def _dmin1(a, b):
    return np.where(a <= b, a, b)


def _qrsolv(r, diag, qtb):
    """qrsolv for n = 1: least squares of r x = qtb, diag x = 0, by one Givens
    rotation; returns (x, sdiag)."""
    rot = diag != 0.0
    small = np.abs(r) < np.abs(diag)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        cotan = r / diag
        sin_a = 0.5 / np.sqrt(0.25 + 0.25 * cotan * cotan)
        cos_a = sin_a * cotan
        tan = diag / r
        cos_b = 0.5 / np.sqrt(0.25 + 0.25 * tan * tan)
        sin_b = cos_b * tan
        cos = np.where(small, cos_a, cos_b)
        sin = np.where(small, sin_a, sin_b)
        sdiag = np.where(rot, cos * r + sin * diag, r)
        wa = np.where(rot, cos * qtb + sin * 0.0, qtb)
        x = np.where(sdiag == 0.0, 0.0, (wa - 0.0) / sdiag)
    return x, sdiag


def _lmpar(r, diag, qtb, delta, par):
    """lmpar for n = 1 (R = r != 0): the step x (lmdif then moves by -x) and
    the Levenberg-Marquardt parameter par."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        x = np.where(r == 0.0, 0.0, qtb / r)          # Gauss-Newton (nsing = 0 if r == 0)
        wa2 = diag * x
        dxnorm = np.abs(wa2)
        fp = dxnorm - delta
        gauss_newton = fp <= 0.1 * delta
        par = np.where(gauss_newton, 0.0, par)
        idx = np.flatnonzero(~gauss_newton)
        if idx.size == 0:
            return x, par
        r_, d_, q_, dl = r[idx], diag[idx], qtb[idx], delta[idx]
        fp_, dx_, w2 = fp[idx], dxnorm[idx], wa2[idx]
        # Lower bound parl (full rank), upper bound paru.
        full = r_ != 0.0
        wa1 = (d_ * (w2 / dx_) - 0.0) / r_
        t = np.abs(wa1)
        parl = np.where(full, ((fp_ / dl) / t) / t, 0.0)
        gnorm = np.abs((0.0 + r_ * q_) / d_)
        paru = gnorm / dl
        paru = np.where(paru == 0.0, DWARF / _dmin1(dl, 0.1), paru)
        p = _dmax1(par[idx], parl)
        p = _dmin1(p, paru)
        p = np.where(p == 0.0, gnorm / dx_, p)
        xs = x[idx]
        live = np.arange(idx.size)
        for it in range(1, 11):
            pl, pu, pp = parl[live], paru[live], p[live]
            pp = np.where(pp == 0.0, _dmax1(DWARF, 0.001 * pu), pp)
            dd = d_[live]
            xl, sdiag = _qrsolv(r_[live], np.sqrt(pp) * dd, q_[live])
            wa2 = dd * xl
            dxn = np.abs(wa2)
            dlt = dl[live]
            fp_old = fp_[live]
            fpn = dxn - dlt
            xs[live] = xl
            p[live] = pp
            fp_[live] = fpn
            stop = ((np.abs(fpn) <= 0.1 * dlt) | ((pl == 0.0) & (fpn <= fp_old) & (fp_old < 0.0))
                    | (it == 10))
            # Newton correction of par.
            t = np.abs((dd * (wa2 / dxn)) / sdiag)
            parc = ((fpn / dlt) / t) / t
            pl = np.where(fpn > 0.0, _dmax1(pl, pp), pl)
            pu = np.where(fpn < 0.0, _dmin1(pu, pp), pu)
            pp = _dmax1(pl, pp + parc)
            go = ~stop
            live = live[go]
            if live.size == 0:
                break
            parl[live], paru[live], p[live] = pl[go], pu[go], pp[go]
        x[idx] = xs
        par[idx] = p
    return x, par


def lmdif1(fcn, count: int, ftol: float, xtol: float, gtol: float, maxfev: int,
           factor: float, x0: float = 0.0):
    """Minimize fcn(x, idx)**2 over scalar x for ``count`` problems, as
    OpenSim's lmdif_C(m=1, n=1, mode=1, epsfcn unused). ``fcn(x, idx)`` returns
    the residuals of problems ``idx`` at x (arrays of len(idx)).

    Returns (x, info, nfev) per problem.
    """
    x = np.full(count, float(x0))
    all_idx = np.arange(count)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        f = fcn(x, all_idx)
    nfev = np.ones(count, dtype=np.int64)
    info = np.zeros(count, dtype=np.int64)
    fnorm = np.abs(f)
    par = np.zeros(count)
    first = np.ones(count, bool)           # iter == 1: no successful step yet
    need_jac = np.ones(count, bool)
    diag = np.zeros(count)
    delta = np.zeros(count)
    xnorm = np.zeros(count)
    gnorm = np.zeros(count)
    r = np.zeros(count)                     # R of the QR factorization of J
    qtf = np.zeros(count)                   # (Q^T f)
    # A NaN initial residual makes fnorm NaN for good: lmdif then rejects
    # every step and stops at maxfev with x unchanged. Skip those 500 rounds.
    active = ~np.isnan(f)
    nfev[~active] = maxfev
    info[~active] = 5
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        while True:
            # --- outer loop: Jacobian, QR, scaling, gradient test.
            jdx = np.flatnonzero(active & need_jac)
            if jdx.size:
                xj, fj = x[jdx], f[jdx]
                jac = (fcn(xj + FD_STEP, jdx) - fj) / FD_STEP
                acnorm = np.abs(jac)
                ajnorm = np.where(jac < 0.0, -acnorm, acnorm)
                zero = acnorm == 0.0
                house = np.where(zero, jac, jac / ajnorm + 1.0)   # Householder vector
                rj = np.where(zero, -0.0, -ajnorm)
                fst = first[jdx]
                d0 = np.where(acnorm == 0.0, 1.0, acnorm)
                dg = np.where(fst, d0, diag[jdx])
                xn0 = np.abs(dg * xj)
                dl0 = factor * xn0
                dl0 = np.where(np.abs(dl0) <= 1e-4, factor, dl0)
                delta[jdx] = np.where(fst, dl0, delta[jdx])
                xnorm[jdx] = np.where(fst, xn0, xnorm[jdx])
                # Q^T f.
                qt = np.where(house != 0.0, fj + house * (-(0.0 + house * fj) / house), fj)
                fn = fnorm[jdx]
                g = np.abs((0.0 + rj * (qt / fn)) / acnorm)
                g = np.where((fn != 0.0) & (acnorm != 0.0), _dmax1(0.0, g), 0.0)
                gnorm[jdx], r[jdx], qtf[jdx] = g, rj, qt
                diag[jdx] = _dmax1(dg, acnorm)
                conv = g <= gtol
                info[jdx[conv]] = 4
                active[jdx[conv]] = False
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            # --- inner loop: one trial step.
            dg, dl, xi, fn = diag[idx], delta[idx], x[idx], fnorm[idx]
            step, pr = _lmpar(r[idx], dg, qtf[idx], dl, par[idx])
            p = -step
            xt = xi + p
            pnorm = np.abs(dg * p)
            fst = first[idx]
            dl = np.where(fst, _dmin1(dl, pnorm), dl)
            ft = fcn(xt, idx)
            nfev[idx] += 1
            fnorm1 = np.abs(ft)
            tr = fnorm1 / fn
            actred = np.where(0.1 * fnorm1 < fn, 1.0 - tr * tr, -1.0)
            temp1 = np.abs(0.0 + r[idx] * p) / fn
            temp2 = (np.sqrt(pr) * pnorm) / fn
            prered = temp1 * temp1 + (temp2 * temp2) / 0.5
            dirder = -(temp1 * temp1 + temp2 * temp2)
            ratio = np.where(prered != 0.0, actred / prered, 0.0)
            # Step bound update.
            shrink = ratio <= 0.25
            tmp = np.where(actred >= 0.0, 0.5, 0.5 * dirder / (dirder + 0.5 * actred))
            tmp = np.where((0.1 * fnorm1 >= fn) | (tmp < 0.1), 0.1, tmp)
            grow = ~shrink & ((pr == 0.0) | (ratio >= 0.75))
            dl = np.where(shrink, tmp * _dmin1(dl, pnorm / 0.1), np.where(grow, pnorm / 0.5, dl))
            pr = np.where(shrink, pr / tmp, np.where(grow, 0.5 * pr, pr))
            delta[idx], par[idx] = dl, pr
            # Successful step.
            ok = ratio >= 1e-4
            okx = idx[ok]
            x[okx] = xt[ok]
            f[okx] = ft[ok]
            fnorm[okx] = fnorm1[ok]
            xnorm[okx] = np.abs(dg[ok] * xt[ok])
            first[okx] = False
            # Convergence and termination tests, in lmdif's order.
            xn = xnorm[idx]
            small = (np.abs(actred) <= ftol) & (prered <= ftol) & (0.5 * ratio <= 1.0)
            xconv = dl <= xtol * xn
            code = np.where(small, 1, 0)
            code = np.where(xconv, 2, code)
            code = np.where(small & xconv, 3, code)
            code = np.where(code == 0,
                            np.select([gnorm[idx] <= MACHEP, dl <= MACHEP * xn,
                                       (np.abs(actred) <= MACHEP) & (prered <= MACHEP)
                                       & (0.5 * ratio <= 1.0), nfev[idx] >= maxfev],
                                      [8, 7, 6, 5], 0),
                            code)
            done = code != 0
            info[idx[done]] = code[done]
            active[idx[done]] = False
            need_jac[idx] = ~(ratio < 1e-4)
    return x, info, nfev
