#!/usr/bin/env python3
"""Reference peer of ctp's Problem 4 NLP in CasADi + Ipopt (exact Hessian).

Mirrors ctp-model (problems.rs Problem4::build / initial_guess,
terms.rs, bspline.rs, flatness.rs, scaling.rs, mission.rs, scenario.rs):
same variables in the same order and scaling, same rows with the same
scaling and bounds, same objective, same starting point. See README.md.

usage: python3 benches/peer/ctp_casadi.py SCENARIO.json [--collocation N]
       [--control-points M] [--out SOLUTION.json] [--json] [--max-iter K]
       [--check-start]
"""

import argparse
import json
import math
import sys
import time

import casadi as ca
import numpy as np

KM = 1000.0      # metres per scaled length unit
TIME = 100.0     # seconds per scaled time unit
SPEED = 100.0    # m/s per scaled speed unit
DEGREE = 3
SEP_WINDOW = 6
INF = math.inf


# --------------------------------------------------------------------------
# Mission (scenario.rs + mission.rs)
# --------------------------------------------------------------------------

def rad(d):
    return math.radians(d)


class Mission:
    def __init__(self, sc, m=None, n_c=None):
        self.name = sc["name"]
        self.g = sc["gravity"]
        self.area = [sc["area"]["x"], sc["area"]["y"]]
        l = sc["limits"]
        self.lim_h = l["h"]
        self.lim_v = l["v"]
        self.lim_gamma = [rad(x) for x in l["gamma_deg"]]
        self.lim_mu = [rad(x) for x in l["mu_deg"]]
        self.lim_nx = l["n_x"]
        self.lim_nh = l["n_h"]
        w = sc["weights"]
        self.weights = [w["time"], w["radar"], w["damage"]]
        self.safety_radius = sc["safety_radius"]
        self.threats = [(t["name"], t["center"], t["radius"]) for t in sc.get("threats", [])]
        self.no_fly = [(z["name"], z["center"], z["radius"]) for z in sc.get("no_fly_zones", [])]
        self.radars = [(r["position"], r["c1"], r["c2"], r["rcs"]) for r in sc.get("radars", [])]
        wp = sc["weapon"]
        self.rel_speed = wp["release_speed"]
        self.rel_gamma = rad(wp["release_gamma_deg"])
        self.rel_alt = wp["release_altitude"]
        self.half_widths = wp["aar_half_widths"]
        tt = wp["terminal_tolerance"]
        self.tol_speed = tt["speed"]
        self.tol_gamma = rad(tt["gamma_deg"])
        self.tol_heading = rad(tt["heading_deg"])
        rs = wp["release_sigma"]
        self.sigma = [rs["x"], rs["y"], rs["h"], rs["v"], rad(rs["gamma_deg"]), rad(rs["psi_deg"])]
        self.samples = [list(s) for s in wp["samples"]]
        self.lethal = wp["lethal_radius"]
        targets = {t["name"]: t["position"] for t in sc["targets"]}
        self.vehicles = []
        for v in sc["vehicles"]:
            tgt = targets[v["target"]]
            psi_a = rad(v["attack_heading_deg"])
            vs = self.rel_speed * math.sin(self.rel_gamma)
            t_fall = (vs + math.sqrt(vs * vs + 2.0 * self.g * (self.rel_alt - tgt[2]))) / self.g
            rb = self.rel_speed * math.cos(self.rel_gamma) * t_fall
            aar = [tgt[0] - rb * math.cos(psi_a), tgt[1] - rb * math.sin(psi_a), self.rel_alt]
            ip = v["initial_position"]
            gamma_s = dist3(ip, aar) / self.lim_v[0]
            c = v["initial_controls"]
            mu0 = rad(c["mu_deg"])
            self.vehicles.append(dict(
                name=v["name"], ip=ip, speed=v["initial_speed"],
                gamma=rad(v["initial_gamma_deg"]), heading=rad(v["initial_heading_deg"]),
                ctrl_a=c["n_h"] * math.cos(mu0), ctrl_nx=c["n_x"], ctrl_b=c["n_h"] * math.sin(mu0),
                target=tgt, aar=aar, gamma_s=gamma_s))
        tm = sc["timing"]
        names = [v["name"] for v in sc["vehicles"]]
        if tm["kind"] == "simultaneous":
            self.timing = ("simultaneous",)
            self.ranks = [0] * len(names)
        else:
            order = [names.index(n) for n in tm["order"]]
            self.timing = ("sequence", order, tm["interval_s"], bool(tm.get("tight", False)))
            self.ranks = [0] * len(names)
            for k, j in enumerate(order):
                self.ranks[j] = k
        d = sc["discretization"]
        self.m = m if m is not None else d["control_points"]
        self.n_c = n_c if n_c is not None else d["collocation_intervals"]


def dist3(a, b):
    return math.sqrt(sum((a[i] - b[i]) ** 2 for i in range(3)))


# --------------------------------------------------------------------------
# Clamped uniform cubic B-spline (bspline.rs)
# --------------------------------------------------------------------------

class Knots:
    def __init__(self, m):
        assert m > DEGREE
        self.m = m
        s = m - DEGREE
        self.spans = s
        self.u = [0.0] * (DEGREE + 1) + [j / s for j in range(1, s)] + [1.0] * (DEGREE + 1)
        tau = ca.SX.sym("tau")
        # Per span: N (values), N', N'' of the four basis functions, as
        # CasADi functions of tau (exact derivatives of the span's cubic).
        self._fun = []
        for k in range(s):
            n = ca.vertcat(*self.basis_values(k, tau))
            d1 = ca.jacobian(n, tau)
            d2 = ca.jacobian(d1, tau)
            self._fun.append(ca.Function("N%d" % k, [tau], [ca.horzcat(n, d1, d2)]))

    def span(self, tau):
        """knots.span: first control point on the span holding tau (clamped)."""
        s = self.spans
        if math.isnan(tau) or tau <= 0.0:
            return 0
        return min(int(math.floor(tau * s)), s - 1)

    def basis_values(self, k, tau):
        """Cox-de Boor values of N_k..N_k+3 with the polynomial of span k
        (Piegl & Tiller A2.2), generic in tau (float or SX)."""
        P = DEGREE
        i = k + P
        u = self.u
        n = [1.0] + [0.0] * P
        left = [0.0] * (P + 1)
        right = [0.0] * (P + 1)
        for j in range(1, P + 1):
            left[j] = tau - u[i + 1 - j]
            right[j] = u[i + j] - tau
            saved = 0.0
            for r in range(j):
                temp = n[r] / (u[i + r + 1] - u[i + 1 + r - j])
                n[r] = saved + right[r + 1] * temp
                saved = left[j - r] * temp
            n[j] = saved
        return n

    def basis_at(self, tau):
        """(first, N[d][i]) at a fixed tau, like Knots::basis_at."""
        k = self.span(tau)
        t = min(max(tau, 0.0), 1.0)
        b = np.array(self._fun[k](t))  # 4 x 3
        return k, b.T  # 3 x 4: row d = derivative order

    def straight_line(self, a, b):
        u = self.u
        cps = []
        for i in range(self.m):
            g = (u[i + 1] + u[i + 2] + u[i + 3]) / 3.0
            cps.append([a[c] + g * (b[c] - a[c]) for c in range(3)])
        return cps


# --------------------------------------------------------------------------
# Flatness map (flatness.rs) and terms (terms.rs), vectorized over points:
# every quantity below is a CasADi column (one entry per collocation point)
# and every operation is elementwise, so one Python call builds all points.
# --------------------------------------------------------------------------

def basis_matrices(knots, taus):
    """Sparse (len(taus) x m) matrices of N, N', N'' at fixed taus: row n
    holds the four basis functions of Knots::basis_at(taus[n])."""
    rows, cols, vals = [], [[]], [[], [], []]
    for r, tau in enumerate(taus):
        first, nb = knots.basis_at(tau)
        for i in range(4):
            rows.append(r)
            cols[0].append(first + i)
            for d in range(3):
                vals[d].append(float(nb[d][i]))
    return [ca.DM.triplet(rows, cols[0], ca.DM(vals[d]), len(taus), knots.m) for d in range(3)]


def spline_point(B, Pm):
    """rho, rho', rho'' (metres) as lists of columns [x, y, h]."""
    out = []
    for d in range(len(B)):
        M = ca.mtimes(B[d], Pm) * KM
        out.append([M[:, c] for c in range(3)])
    return out


def flat_state(pt, t, g):
    p, d1, d2 = pt
    xd, yd, hd = d1
    xdd, ydd, hdd = d2
    s2 = xd * xd + yd * yd
    s = ca.sqrt(s2)
    vv = ca.sqrt(s2 + hd * hd)
    v = vv / t
    gamma = ca.atan2(hd, s)
    psi = ca.atan2(yd, xd)
    vd = (xd * xdd + yd * ydd + hd * hdd) / vv
    sd = (xd * xdd + yd * ydd) / s
    gammad = (hdd * s - hd * sd) / (s2 + hd * hd)
    psid = (xd * ydd - yd * xdd) / s2
    gt2 = t * t * g
    n_x = vd / gt2 + ca.sin(gamma)
    cg = ca.cos(gamma)
    a = (vv * gammad) / gt2 + cg
    b = vv * psid * cg / gt2
    return dict(pos=p, v=v, gamma=gamma, psi=psi, n_x=n_x, a=a, b=b)


def angle_between(a, b):
    cross = a[0] * b[1] - a[1] * b[0]
    dot = a[0] * b[0] + a[1] * b[1]
    return ca.atan2(cross, dot)


def prd(p, radars):
    keep = 1.0
    for pos, c1, c2, rcs in radars:
        d = [p[k] - pos[k] for k in range(3)]
        r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        q = r2 * r2 * (c2 / rcs)
        qc = q if c1 == 1.0 else q ** c1
        pd = 1.0 / (qc + 1.0)
        keep = keep * (1.0 - pd)
    return 1.0 - keep


def damage_probability(rel, ms, target):
    """Mean of D_s over the fixed samples (vectorized over the samples)."""
    g = ms.g
    xi = np.array(ms.samples, dtype=float)
    x, y, h, v, gm, ps = [rel[k] + ca.DM(ms.sigma[k] * xi[:, k]) for k in range(6)]
    vs = v * ca.sin(gm)
    ts = (vs + ca.sqrt(vs * vs + (h - target[2]) * (2.0 * g))) / g
    vh = v * ca.cos(gm) * ts
    ex = x + vh * ca.cos(ps) - target[0]
    ey = y + vh * ca.sin(ps) - target[1]
    return ca.sum1(ca.exp((ex * ex + ey * ey) * (-0.5 / (ms.lethal * ms.lethal)))) / len(ms.samples)


def basis_values_vec(knots, spans, tau):
    """Knots::basis_values(span_n, tau_n) for a column of spans (ints) and a
    column tau (SX): the same Cox-de Boor recursion with per-row knots."""
    P = DEGREE
    u = knots.u
    i = [k + P for k in spans]

    def kv(off):
        return ca.DM([u[ii + off] for ii in i])

    n = [ca.DM.ones(len(spans), 1)] + [0.0] * P
    left = [0.0] * (P + 1)
    right = [0.0] * (P + 1)
    for j in range(1, P + 1):
        left[j] = tau - kv(1 - j)
        right[j] = kv(j) - tau
        saved = 0.0
        for r in range(j):
            temp = n[r] / (kv(r + 1) - kv(1 + r - j))
            n[r] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        n[j] = saved
    return n


# --------------------------------------------------------------------------
# Problem 4 (problems.rs)
# --------------------------------------------------------------------------

def initial_guess(ms, knots):
    out = []
    for v in ms.vehicles:
        length = dist3(v["ip"], v["aar"])
        out.append(dict(duration=length / v["speed"],
                        cps=knots.straight_line(v["ip"], v["aar"])))
    return out


def build(ms, knots, start):
    m = knots.m
    n_c = ms.n_c
    nv = len(ms.vehicles)
    xs, lbx, ubx, x0 = [], [], [], []
    P, T = [], []
    for j, v in enumerate(ms.vehicles):
        cp = ca.SX.sym(v["name"] + ".P", 3 * m)
        xs.append(cp)
        for i in range(m):
            for c in range(3):
                lbx.append(-INF)
                ubx.append(INF)
                x0.append(start[j]["cps"][i][c] / KM)
        # T is positive: not faster than the straight line at v_max to the
        # nearest corner of the AAR box; at most 10 Gamma.
        hw = ms.half_widths
        reach = max(dist3(v["ip"], v["aar"]) - math.sqrt(hw[0] ** 2 + hw[1] ** 2 + hw[2] ** 2), 0.0)
        t_lo = max(reach / ms.lim_v[1], 1.0)
        lo, hi = t_lo / TIME, 10.0 * v["gamma_s"] / TIME
        t = ca.SX.sym(v["name"] + ".T")
        xs.append(t)
        lbx.append(lo)
        ubx.append(hi)
        x0.append(min(max(start[j]["duration"] / TIME, lo), hi))
        P.append(ca.reshape(cp, 3, m).T)  # m x 3, row i = control point i (km)
        T.append(t)

    g_parts, lbg, ubg, names = [], [], [], []

    def base(j):
        return j * (3 * m + 1)

    groups = []  # for the Hessian of the Lagrangian (see hessian_lagrangian)

    def block(exprs, bounds, rnames):
        """Rows of one block: exprs are columns (one entry per point), the
        rows are emitted point-major (all rows of point 0, then point 1 ...)
        like ctp's term-by-term order. Returns the index of the first row."""
        first_row = len(lbg)
        M = ca.horzcat(*exprs)
        g_parts.append(ca.vec(M.T))
        npt = M.shape[0]
        for n in range(npt):
            for (lo, hi), rn in zip(bounds, rnames):
                lbg.append(lo)
                ubg.append(hi)
                names.append(rn(n))
        return first_row

    obj_terms = []
    taus = [n / n_c for n in range(n_c + 1)]
    Bgrid = basis_matrices(knots, taus)
    B0 = basis_matrices(knots, [0.0])
    B1 = basis_matrices(knots, [1.0])
    wt, wr, wd = ms.weights
    mu_lo, mu_hi = ms.lim_mu
    nh_lo = ms.lim_nh[0] ** 2 if ms.lim_nh[0] > 0.0 else -INF
    for j, v in enumerate(ms.vehicles):
        nm = v["name"]
        Pj, tj = P[j], T[j] * TIME
        pt = spline_point(Bgrid, Pj)
        pos = pt[0]
        st = flat_state(pt, tj, ms.g)
        exprs = [pos[0] / KM, pos[1] / KM,
                 st["pos"][2] / KM,
                 st["v"] / SPEED,
                 st["gamma"],
                 st["a"] * math.sin(mu_hi) - st["b"] * math.cos(mu_hi),
                 st["b"] * math.cos(mu_lo) - st["a"] * math.sin(mu_lo),
                 st["n_x"],
                 st["a"] * st["a"] + st["b"] * st["b"]]
        bounds = [(ms.area[0][0] / KM, ms.area[0][1] / KM),
                  (ms.area[1][0] / KM, ms.area[1][1] / KM),
                  (ms.lim_h[0] / KM, ms.lim_h[1] / KM),
                  (ms.lim_v[0] / SPEED, ms.lim_v[1] / SPEED),
                  (ms.lim_gamma[0], ms.lim_gamma[1]),
                  (0.0, INF),
                  (0.0, INF),
                  (ms.lim_nx[0], ms.lim_nx[1]),
                  (nh_lo, ms.lim_nh[1] ** 2)]
        rnames = [(lambda s: (lambda n: "%s.%s[%d]" % (nm, s, n)))(s)
                  for s in ["area.x", "area.y", "h", "v", "gamma", "mu_hi", "mu_lo", "n_x", "n_h"]]
        for tn, c, r in ms.threats:
            d = [(pos[k] - c[k]) / KM for k in range(3)]
            exprs.append(ca.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))
            bounds.append((r / KM, INF))
            rnames.append((lambda s: (lambda n: "%s.threat.%s[%d]" % (nm, s, n)))(tn))
        for zn, c, r in ms.no_fly:
            dx = (pos[0] - c[0]) / KM
            dy = (pos[1] - c[1]) / KM
            exprs.append(ca.sqrt(dx * dx + dy * dy))
            bounds.append((r / KM, INF))
            rnames.append((lambda s: (lambda n: "%s.nofly.%s[%d]" % (nm, s, n)))(zn))
        r0 = block(exprs, bounds, rnames)
        npr = len(exprs)
        wtrap = [(0.5 if n == 0 or n == n_c else 1.0) / n_c for n in range(n_c + 1)]
        tvar = base(j) + 3 * m
        for n, tau in enumerate(taus):
            first, nb = knots.basis_at(tau)
            idx = [base(j) + 3 * (first + i) + c for i in range(4) for c in range(3)] + [tvar]
            groups.append(("point", j, idx, [float(v_) for v_ in np.ravel(nb)],
                           r0 + n * npr, npr, wr * wtrap[n] if (ms.radars and wr != 0.0) else 0.0))
        # initial conditions Phi_0 (9 rows, == 0)
        pt0 = spline_point(B0, Pj)
        st0 = flat_state(pt0, tj, ms.g)
        h0 = v["heading"]
        init = [(st0["pos"][c] - v["ip"][c]) / KM for c in range(3)]
        init += [(st0["v"] - v["speed"]) / SPEED, st0["gamma"] - v["gamma"],
                 angle_between([pt0[1][0], pt0[1][1]], [math.cos(h0), math.sin(h0)]),
                 st0["n_x"] - v["ctrl_nx"], st0["a"] - v["ctrl_a"], st0["b"] - v["ctrl_b"]]
        first, nb = knots.basis_at(0.0)
        idx = [base(j) + 3 * (first + i) + c for i in range(4) for c in range(3)] + [tvar]
        groups.append(("initial", j, idx, [float(v_) for v_ in np.ravel(nb)], len(lbg), 9, 0.0))
        block(init, [(0.0, 0.0)] * 9,
              [(lambda s: (lambda n: "%s.initial.%s" % (nm, s)))(s)
               for s in ["x", "y", "h", "speed", "gamma", "heading", "n_x", "A", "B"]])
        # terminal conditions (6 rows)
        pt1 = spline_point(B1, Pj)
        st1 = flat_state(pt1, tj, ms.g)
        term = [(st1["pos"][c] - v["aar"][c]) / KM for c in range(3)]
        to_target = [-st1["pos"][0] + v["target"][0], -st1["pos"][1] + v["target"][1]]
        term += [(st1["v"] - ms.rel_speed) / SPEED, st1["gamma"] - ms.rel_gamma,
                 angle_between([pt1[1][0], pt1[1][1]], to_target)]
        tol = [ms.half_widths[0] / KM, ms.half_widths[1] / KM, ms.half_widths[2] / KM,
               ms.tol_speed / SPEED, ms.tol_gamma, ms.tol_heading]
        first, nb = knots.basis_at(1.0)
        idx = [base(j) + 3 * (first + i) + c for i in range(4) for c in range(3)] + [tvar]
        groups.append(("terminal", j, idx, [float(v_) for v_ in np.ravel(nb)], len(lbg), 6, wd))
        block(term, [(-t_, t_) for t_ in tol],
              [(lambda s: (lambda n: "%s.terminal.%s" % (nm, s)))(s)
               for s in ["x", "y", "h", "speed", "gamma", "heading"]])
        # objective (eqs 10-12, 23)
        obj_terms.append(T[j] * (TIME * wt / v["gamma_s"]))
        if ms.radars and wr != 0.0:
            w = np.array([(0.5 if n == 0 or n == n_c else 1.0) / n_c for n in range(n_c + 1)])
            obj_terms.append(ca.dot(ca.DM(wr * w), prd(pos, ms.radars)))
        if wd != 0.0:
            rel = [st1["pos"][0], st1["pos"][1], st1["pos"][2], st1["v"], st1["gamma"], st1["psi"]]
            obj_terms.append((1.0 - damage_probability(rel, ms, v["target"])) * wd)
    # timing (eq 8)
    if ms.timing[0] == "simultaneous":
        for j in range(1, nv):
            nm = "timing[%s,%s]" % (ms.vehicles[0]["name"], ms.vehicles[j]["name"])
            block([T[j] - T[0]], [(0.0, 0.0)], [lambda n, nm=nm: nm])
    else:
        _, order, interval, tight = ms.timing
        for a, c in zip(order[:-1], order[1:]):
            nm = "timing[%s,%s]" % (ms.vehicles[a]["name"], ms.vehicles[c]["name"])
            block([T[c] - T[a]], [(interval / TIME, interval / TIME if tight else INF)],
                  [lambda n, nm=nm: nm])
    # collision avoidance at common true times (eq 7): the earlier vehicle at
    # tau = frac, the later one at tau = frac T_e / T_l (symbolic), on the
    # cubic of the span of tau clamped to the 6-point window chosen from the
    # starting point (SeparationTerm).
    s = knots.spans
    frac = ca.DM(taus)
    for j in range(nv):
        for k in range(j + 1, nv):
            e, l = (k, j) if ms.ranks[k] < ms.ranks[j] else (j, k)
            pair = "separation[%s,%s]" % (ms.vehicles[j]["name"], ms.vehicles[k]["name"])
            ratio = start[e]["duration"] / start[l]["duration"]
            pe = spline_point(Bgrid[:1], P[e])[0]
            wfirst = [min(max(knots.span(f * ratio) - 1, 0), m - SEP_WINDOW) for f in taus]
            tau = T[e] / T[l] * frac
            pieces = []
            for q in range(SEP_WINDOW - 3):
                spans = [w_ + q for w_ in wfirst]
                nb = basis_values_vec(knots, spans, tau)
                pl = 0.0
                for i in range(4):
                    S = ca.DM(ca.Sparsity.triplet(len(taus), m, list(range(len(taus))),
                                                  [sp + i for sp in spans]), 1.0)
                    pl = pl + ca.mtimes(S, P[l]) * ca.repmat(nb[i], 1, 3)
                pieces.append(pl * KM)
            b0 = ca.DM([(w_ + 1) / s for w_ in wfirst])
            b1 = ca.DM([(w_ + 2) / s for w_ in wfirst])
            c0 = ca.repmat(tau < b0, 1, 3)
            c1 = ca.repmat(tau < b1, 1, 3)
            plm = ca.if_else(c0, pieces[0], ca.if_else(c1, pieces[1], pieces[2]))
            d = [(pe[c] - plm[:, c]) / KM for c in range(3)]
            r0 = len(lbg)
            for n, tau_n in enumerate(taus):
                first_e, nb_e = knots.basis_at(tau_n)
                w_ = wfirst[n]
                idx = ([base(e) + 3 * (first_e + i) + c for i in range(4) for c in range(3)]
                       + [base(e) + 3 * m]
                       + [base(l) + 3 * (w_ + q) + c for q in range(SEP_WINDOW) for c in range(3)]
                       + [base(l) + 3 * m])
                prm = ([float(v_) for v_ in nb_e[0]] + [tau_n]
                       + [knots.u[w_ + 1 + t_] for t_ in range(8)] + [(w_ + 1) / s, (w_ + 2) / s])
                groups.append(("sep", None, idx, prm, r0 + n, 1, 0.0))
            block([ca.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])],
                  [(ms.safety_radius / KM, INF)],
                  [lambda n, pair=pair: "%s[%d]" % (pair, n)])
    f = 0.0
    for o in obj_terms:
        f = f + o
    x = ca.vertcat(*xs)
    gvec = ca.vertcat(*g_parts)
    return dict(x=x, f=f, g=gvec, lbx=np.array(lbx), ubx=np.array(ubx), x0=np.array(x0),
                lbg=np.array(lbg), ubg=np.array(ubg), names=names, groups=groups)


# --------------------------------------------------------------------------
# Exact Hessian of the Lagrangian, assembled term by term
# --------------------------------------------------------------------------
# CasADi's own Hessian of the whole SX graph (forward-over-reverse with one
# sweep of the whole graph per colour) takes ~10 s here.  The Lagrangian is
# a sum of small terms on 13 (point terms) or 32 (separation) variables, as
# in ctp; so each term kind is written once on local symbols, its 13x13 /
# 32x32 Hessian is taken symbolically, and the global Hessian is the sum of
# the local ones called at the global symbols.  Same exact second
# derivatives (checked against CasADi's own by --check-hessian).

def local_point(xl, N):
    """rho, rho', rho'' (metres, lists of scalars) from 12 local scaled
    control points and the 3x4 basis N (row-major flat)."""
    return [[sum(xl[3 * i + c] * N[4 * d + i] for i in range(4)) * KM for c in range(3)]
            for d in range(3)]


def local_basis_values(uu, tau):
    """Knots::basis_values on the span whose knots u[sp+1..sp+6] are uu."""
    P = DEGREE
    n = [1.0] + [0.0] * P
    left = [0.0] * (P + 1)
    right = [0.0] * (P + 1)
    for j in range(1, P + 1):
        left[j] = tau - uu[3 - j]
        right[j] = uu[j + 2] - tau
        saved = 0.0
        for r in range(j):
            temp = n[r] / (uu[r + 3] - uu[r + 3 - j])
            n[r] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        n[j] = saved
    return n


def local_functions(ms, v):
    """Hessian functions of the Lagrangian contributions of one vehicle."""
    xl = ca.SX.sym("xl", 13)
    N = ca.SX.sym("N", 12)
    sig = ca.SX.sym("sig")
    pt = local_point(xl, N)
    t = xl[12] * TIME
    st = flat_state(pt, t, ms.g)
    pos = pt[0]
    mu_lo, mu_hi = ms.lim_mu
    rows = [pos[0] / KM, pos[1] / KM, st["pos"][2] / KM, st["v"] / SPEED, st["gamma"],
            st["a"] * math.sin(mu_hi) - st["b"] * math.cos(mu_hi),
            st["b"] * math.cos(mu_lo) - st["a"] * math.sin(mu_lo),
            st["n_x"], st["a"] * st["a"] + st["b"] * st["b"]]
    for _, c, _r in ms.threats:
        d = [(pos[k] - c[k]) / KM for k in range(3)]
        rows.append(ca.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))
    for _, c, _r in ms.no_fly:
        dx = (pos[0] - c[0]) / KM
        dy = (pos[1] - c[1]) / KM
        rows.append(ca.sqrt(dx * dx + dy * dy))
    lam = ca.SX.sym("lam", len(rows))
    L = ca.dot(lam, ca.vertcat(*rows))
    if ms.radars:
        L = L + sig * prd(pos, ms.radars)
    out = {"point": ca.Function("H_point", [xl, N, lam, sig], [ca.hessian(L, xl)[0]])}
    h0 = v["heading"]
    init = [(st["pos"][c] - v["ip"][c]) / KM for c in range(3)]
    init += [(st["v"] - v["speed"]) / SPEED, st["gamma"] - v["gamma"],
             angle_between([pt[1][0], pt[1][1]], [math.cos(h0), math.sin(h0)]),
             st["n_x"] - v["ctrl_nx"], st["a"] - v["ctrl_a"], st["b"] - v["ctrl_b"]]
    lam9 = ca.SX.sym("lam", 9)
    L = ca.dot(lam9, ca.vertcat(*init))
    out["initial"] = ca.Function("H_initial", [xl, N, lam9, sig], [ca.hessian(L, xl)[0]])
    term = [(st["pos"][c] - v["aar"][c]) / KM for c in range(3)]
    to_target = [-st["pos"][0] + v["target"][0], -st["pos"][1] + v["target"][1]]
    term += [(st["v"] - ms.rel_speed) / SPEED, st["gamma"] - ms.rel_gamma,
             angle_between([pt[1][0], pt[1][1]], to_target)]
    lam6 = ca.SX.sym("lam", 6)
    L = ca.dot(lam6, ca.vertcat(*term))
    rel = [st["pos"][0], st["pos"][1], st["pos"][2], st["v"], st["gamma"], st["psi"]]
    L = L + sig * (1.0 - damage_probability(rel, ms, v["target"]))
    out["terminal"] = ca.Function("H_terminal", [xl, N, lam6, sig], [ca.hessian(L, xl)[0]])
    return out


def local_separation():
    xl = ca.SX.sym("xl", 32)
    prm = ca.SX.sym("prm", 15)  # Ne(4), frac, u[w+1..w+8], b0, b1
    lam = ca.SX.sym("lam")
    pe = [sum(xl[3 * i + c] * prm[i] for i in range(4)) * KM for c in range(3)]
    tau = xl[12] / xl[31] * prm[4]
    pieces = []
    for q in range(3):
        nb = local_basis_values([prm[5 + q + t_] for t_ in range(6)], tau)
        pieces.append([sum(xl[13 + 3 * (q + i) + c] * nb[i] for i in range(4)) * KM
                       for c in range(3)])
    pl = [ca.if_else(tau < prm[13], pieces[0][c],
                     ca.if_else(tau < prm[14], pieces[1][c], pieces[2][c])) for c in range(3)]
    d = [(pe[c] - pl[c]) / KM for c in range(3)]
    L = lam * ca.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    return ca.Function("H_sep", [xl, prm, lam], [ca.hessian(L, xl)[0]])


def hessian_lagrangian(ms, nlp):
    """hess_lag Function for nlpsol: (x, p, lam_f, lam_g) -> triu(H)."""
    x = nlp["x"]
    nx = x.numel()
    ng = nlp["g"].numel()
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", ng)
    p = ca.SX.sym("p", 0)
    loc = [local_functions(ms, v) for v in ms.vehicles]
    hsep = local_separation() if any(gr[0] == "sep" for gr in nlp["groups"]) else None
    H = ca.SX(nx, nx)
    for kind, j, idx, prm, r0, nr, w in nlp["groups"]:
        xs = x[idx]
        lg = lam_g[r0:r0 + nr]
        if kind == "sep":
            hl = hsep(xs, ca.DM(prm), lg)
        else:
            hl = loc[j][kind](xs, ca.DM(prm), lg, lam_f * w)
        S = ca.DM(ca.Sparsity.triplet(len(idx), nx, list(range(len(idx))), idx), 1.0)
        H = H + ca.mtimes(ca.mtimes(S.T, hl), S)
    return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(H)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


def max_violation(x, g, nlp):
    v = 0.0
    v = max(v, float(np.max(np.maximum(nlp["lbg"] - g, g - nlp["ubg"]), initial=0.0)))
    v = max(v, float(np.max(np.maximum(nlp["lbx"] - x, x - nlp["ubx"]), initial=0.0)))
    return v


def check_hessian(ms, nlp, trials=3, seed=1):
    """Largest difference between the term-by-term Hessian and CasADi's own
    Hessian of f + lam_g' g (whole graph), at perturbed starting points."""
    rng = np.random.default_rng(seed)
    x, f, g = nlp["x"], nlp["f"], nlp["g"]
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", g.numel())
    t = time.perf_counter()
    Hauto = ca.Function("ha", [x, lam_f, lam_g],
                        [ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])])
    t_auto = time.perf_counter() - t
    t = time.perf_counter()
    Hmine = hessian_lagrangian(ms, nlp)
    t_mine = time.perf_counter() - t
    worst = 0.0
    for _ in range(trials):
        xv = nlp["x0"] * (1.0 + 0.02 * rng.standard_normal(nlp["x0"].shape))
        lf = float(rng.uniform(0.5, 2.0))
        lg = rng.standard_normal(g.numel())
        A = ca.densify(Hauto(xv, lf, lg)).full()
        B = ca.densify(Hmine(xv, ca.DM(0, 1), lf, lg)).full()
        worst = max(worst, float(np.max(np.abs(A - B)) / max(1.0, np.max(np.abs(A)))))
    print(json.dumps({"hessian_max_rel_diff": worst, "auto_build_s": t_auto,
                      "termwise_build_s": t_mine}))


def decode(ms, knots, x):
    m = knots.m
    nvv = 3 * m + 1
    out = []
    for j, v in enumerate(ms.vehicles):
        b = j * nvv
        cps = [[float(x[b + 3 * i + c]) * KM for c in range(3)] for i in range(m)]
        out.append(dict(name=v["name"], duration_s=float(x[b + 3 * m]) * TIME, degree=DEGREE,
                        knots=list(knots.u), control_points=cps))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--collocation", type=int, default=None)
    ap.add_argument("--control-points", type=int, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--json", action="store_true", help="print the record as one JSON line only")
    ap.add_argument("--max-iter", type=int, default=300, help="Ipopt max_iter (ctp solve default 300)")
    ap.add_argument("--print-level", type=int, default=0)
    ap.add_argument("--auto-hessian", action="store_true",
                    help="let CasADi differentiate the whole graph (slow build) instead of "
                         "the term-by-term exact Hessian")
    ap.add_argument("--check-hessian", action="store_true",
                    help="compare the term-by-term Hessian with CasADi's own at random points and exit")
    ap.add_argument("--check-start", action="store_true",
                    help="print objective / row values at the starting point and exit "
                         "(with --out: write the starting point as a solution file)")
    a = ap.parse_args(argv)
    with open(a.scenario) as fh:
        sc = json.load(fh)

    t0 = time.perf_counter()
    ms = Mission(sc, a.control_points, a.collocation)
    if ms.m < 4 or (len(ms.vehicles) > 1 and ms.m < SEP_WINDOW):
        sys.exit("control_points too small")
    knots = Knots(ms.m)
    start = initial_guess(ms, knots)
    nlp = build(ms, knots, start)
    prob = {"x": nlp["x"], "f": nlp["f"], "g": nlp["g"]}
    if a.check_hessian:
        check_hessian(ms, nlp)
        return
    opts = {
        "print_time": False,
        "ipopt.print_level": a.print_level,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-6,
        "ipopt.constr_viol_tol": 1e-6,
        "ipopt.max_iter": a.max_iter,
        "ipopt.max_cpu_time": 600.0,
    }
    if not a.auto_hessian:
        opts["hess_lag"] = hessian_lagrangian(ms, nlp)
    solver = ca.nlpsol("solver", "ipopt", prob, opts)
    build_s = time.perf_counter() - t0

    if a.check_start:
        fg = ca.Function("fg", [nlp["x"]], [nlp["f"], nlp["g"]])
        f0, g0 = fg(nlp["x0"])
        g0 = np.array(g0).ravel()
        rec = {"objective": float(f0), "max_violation": max_violation(nlp["x0"], g0, nlp),
               "rows": {n: [float(v), float(lo), float(hi)]
                        for n, v, lo, hi in zip(nlp["names"], g0, nlp["lbg"], nlp["ubg"])},
               "x0": nlp["x0"].tolist(), "lbx": nlp["lbx"].tolist(), "ubx": nlp["ubx"].tolist()}
        if a.out:
            with open(a.out, "w") as fh:
                json.dump({"scenario": ms.name, "objective": rec["objective"],
                           "vehicles": decode(ms, knots, nlp["x0"])}, fh, indent=1)
        if a.json:
            print(json.dumps(rec))
        else:
            worst = sorted(rec["rows"].items(),
                           key=lambda kv: -max(kv[1][1] - kv[1][0], kv[1][0] - kv[1][2], 0.0))[:8]
            print(json.dumps({"objective": rec["objective"], "max_violation": rec["max_violation"],
                              "rows": len(rec["rows"]), "worst_rows": dict(worst)}, indent=1))
        return

    t1 = time.perf_counter()
    sol = solver(x0=nlp["x0"], lbx=nlp["lbx"], ubx=nlp["ubx"], lbg=nlp["lbg"], ubg=nlp["ubg"])
    solve_s = time.perf_counter() - t1
    st = solver.stats()
    x = np.array(sol["x"]).ravel()
    g = np.array(sol["g"]).ravel()
    rec = {
        "scenario": ms.name,
        "collocation": ms.n_c,
        "control_points": ms.m,
        "variables": int(nlp["x"].numel()),
        "constraints": int(nlp["g"].numel()),
        "build_s": build_s,
        "solve_s": solve_s,
        # CasADi's function evaluations inside the solve (wall)
        "eval_s": sum(v for k, v in st.items() if k.startswith("t_wall_nlp_")),
        "iterations": int(st.get("iter_count", -1)),
        "objective": float(sol["f"]),
        "status": st.get("return_status", "?"),
        "max_violation": max_violation(x, g, nlp),
    }
    if a.out:
        out = {"scenario": ms.name, "objective": rec["objective"],
               "vehicles": decode(ms, knots, x),
               "solver": "casadi-ipopt (benches/peer/ctp_casadi.py)",
               "peer_record": rec}
        with open(a.out, "w") as fh:
            json.dump(out, fh, indent=1)
    if a.json:
        print(json.dumps(rec))
    else:
        print(json.dumps(rec, indent=1))


if __name__ == "__main__":
    main()
