"""Derive the aerial manipulator's equations of motion symbolically and write numpy code.

Run ``python tools/generate_dynamics.py`` to (re)write ``aerogs_cli/airframe/_generated.py``
and the C99 twin ``aerogs_cli/flight/c/dynamics.inc`` (G, and M and N for the compiled
plant and computed torque); ``python tools/generate_dynamics.py --check`` exits with
status 1 if either file is not what this script would write now (0 if both are current).

Derivation
----------
Coordinates ``q = [z, phi, theta, psi, eps1, eps2]``, ZYX attitude
``R = Rz(psi) Ry(theta) Rx(phi)``, body rate ``w_B = W(Omega) Omega_dot``.  For every
body the velocity of its centre of mass is written in the UAV body frame,
``v = R^T e_z z_dot + w_B x r + r_dot`` (the rotation does not change lengths), and its
angular velocity in its own frame.  Then

* ``M = sum_b m_b Jv_b^T Jv_b + Jw_b^T I_b Jw_b`` (``Jv``, ``Jw``: Jacobians w.r.t. q_dot),
* ``V = g sum_b m_b e_z^T (z e_z + R r_b)``, ``G = dV/dq``,
* ``C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k`` (Christoffel),
* ``N = C qd + G``, generated directly as ``Mdot qd - 1/2 d(qd^T M qd)/dq + G``
  (the same vector, a shorter expression).

Everything is polynomial in the sines and cosines of phi, theta, eps1 and eps1+eps2, in
q_dot and in the physical parameters, so the algebra is done in an exact polynomial
ring (fast, canonical, deterministic).  Every result is reduced modulo
``cos^2 + sin^2 - 1`` for each of the four angles (a Groebner basis, so the normal form
is unique: no spurious non-zero entries), then converted to sympy, passed through
``sympy.cse`` and printed as numpy code.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.rings import ring
from sympy.printing.c import C99CodePrinter
from sympy.printing.numpy import NumPyPrinter

__all__ = ["render", "render_c", "main", "OUTPUT", "OUTPUT_C"]

OUTPUT = Path(__file__).resolve().parent.parent / "aerogs_cli" / "airframe" / "_generated.py"
OUTPUT_C = Path(__file__).resolve().parent.parent / "aerogs_cli" / "flight" / "c" / "dynamics.inc"

Q_NAMES = ("z", "phi", "theta", "psi", "eps1", "eps2")
QD_NAMES = ("dz", "dphi", "dtheta", "dpsi", "deps1", "deps2")
PARAM_NAMES = (
    "m_uav", "Ix", "Iy", "Iz", "r0x", "r0y", "r0z",
    "L1", "m1", "L2", "m2", "g", "m_p", "a", "b", "c",
)
# (cosine, sine, angle expression) of the four angles the model depends on.
TRIG = (
    ("cphi", "sphi", "phi"),
    ("cth", "sth", "theta"),
    ("c1", "s1", "eps1"),
    ("c12", "s12", "eps1 + eps2"),
)


def _derive():
    """Return the polynomial ring and the derived quantities as ring elements."""
    trig_names = [n for cs in TRIG for n in cs[:2]]
    names = trig_names + ["z"] + list(QD_NAMES) + list(PARAM_NAMES)
    Rg, *gens = ring(",".join(names), QQ)
    G_ = dict(zip(names, gens))
    cphi, sphi, cth, sth, c1, s1, c12, s12 = (G_[n] for n in trig_names)
    z = G_["z"]
    qd = [G_[n] for n in QD_NAMES]
    (m_uav, Ix, Iy, Iz, r0x, r0y, r0z, L1, m1, L2, m2, g, m_p, a, b, c) = (
        G_[n] for n in PARAM_NAMES
    )
    zero, one = Rg.zero, Rg.one
    half = QQ(1, 2)
    twelfth = QQ(1, 12)

    def cross(u, v):
        return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    def ry_T(cs, sn, v):  # Ry(angle)^T v
        return [cs * v[0] - sn * v[2], v[1], sn * v[0] + cs * v[2]]

    def ry_down(cs, sn, length):  # Ry(angle) [0, 0, -length]
        return [-sn * length, zero, -cs * length]

    # Derivative of a ring element w.r.t. each coordinate (chain rule through sin/cos).
    def d_dq(f, i):
        if i == 0:
            return f.diff(z)
        if i == 1:
            return f.diff(sphi) * cphi - f.diff(cphi) * sphi
        if i == 2:
            return f.diff(sth) * cth - f.diff(cth) * sth
        if i == 3:
            return zero
        d12 = f.diff(s12) * c12 - f.diff(c12) * s12
        if i == 4:
            return f.diff(s1) * c1 - f.diff(c1) * s1 + d12
        return d12

    basis = [cphi**2 + sphi**2 - one, cth**2 + sth**2 - one, c1**2 + s1**2 - one,
             c12**2 + s12**2 - one]

    def red(f):
        return f.rem(basis)

    dz, dphi, dth, dpsi, de1, de2 = qd
    # Body rate w_B = W Omega_dot and R^T e_z (third row of R).
    wB = [dphi - sth * dpsi, cphi * dth + sphi * cth * dpsi, -sphi * dth + cphi * cth * dpsi]
    ez_B = [-sth, sphi * cth, cphi * cth]
    r0 = [r0x, r0y, r0z]
    tip1 = [r0[k] + ry_down(c1, s1, L1)[k] for k in range(3)]
    bodies = []  # (mass, position r in {B}, rate of r in {B}, ang. vel. in own frame, inertia diag)
    # UAV
    bodies.append((m_uav, [zero] * 3, [zero] * 3, wB, (Ix, Iy, Iz)))
    # link 1
    r1 = [r0[k] + ry_down(c1, s1, L1 * half)[k] for k in range(3)]
    r1d = [-c1 * L1 * half * de1, zero, s1 * L1 * half * de1]
    w1 = ry_T(c1, s1, [wB[0], wB[1] + de1, wB[2]])
    I1 = m1 * L1**2 * twelfth
    bodies.append((m1, r1, r1d, w1, (I1, I1, zero)))
    # link 2 (+ payload, same frame)
    tip1d = [-c1 * L1 * de1, zero, s1 * L1 * de1]
    de12 = de1 + de2
    w2 = ry_T(c12, s12, [wB[0], wB[1] + de12, wB[2]])
    r2 = [tip1[k] + ry_down(c12, s12, L2 * half)[k] for k in range(3)]
    r2d = [tip1d[0] - c12 * L2 * half * de12, zero, tip1d[2] + s12 * L2 * half * de12]
    I2 = m2 * L2**2 * twelfth
    Ip = (m_p * twelfth * (b**2 + c**2), m_p * twelfth * (a**2 + c**2),
          m_p * twelfth * (a**2 + b**2))
    bodies.append((m2, r2, r2d, w2, (I2 + Ip[0], I2 + Ip[1], Ip[2])))
    # payload translation (its rotation is in link 2's inertia above)
    rp = [tip1[k] + ry_down(c12, s12, L2)[k] for k in range(3)]
    rpd = [tip1d[0] - c12 * L2 * de12, zero, tip1d[2] + s12 * L2 * de12]
    bodies.append((m_p, rp, rpd, [zero] * 3, (zero, zero, zero)))

    def jac(vec):  # 3 x 6 Jacobian w.r.t. q_dot of a vector linear in q_dot
        return [[comp.diff(v) for v in qd] for comp in vec]

    M = [[zero] * 6 for _ in range(6)]
    V = zero
    for mass, r, rd, w, inertia in bodies:
        wxr = cross(wB, r)
        v = [ez_B[k] * dz + wxr[k] + rd[k] for k in range(3)]
        Jv = jac(v)
        Jw = jac(w)
        for i in range(6):
            for j in range(i, 6):
                t = mass * sum((Jv[k][i] * Jv[k][j] for k in range(3)), zero)
                t += sum((inertia[k] * Jw[k][i] * Jw[k][j] for k in range(3)), zero)
                M[i][j] += t
        V += mass * g * (z + dot(ez_B, r))
    for i in range(6):
        for j in range(i, 6):
            M[i][j] = red(M[i][j])
            M[j][i] = M[i][j]
    V = red(V)
    G = [red(d_dq(V, i)) for i in range(6)]
    dM = [[[d_dq(M[i][j], k) for j in range(6)] for i in range(6)] for k in range(6)]
    C = [[red(sum((half * (dM[k][i][j] + dM[j][i][k] - dM[i][j][k]) * qd[k]
                   for k in range(6)), zero))
          for j in range(6)] for i in range(6)]
    # N = Mdot qd - 1/2 d(qd^T M qd)/dq + G
    Mdot = [[sum((dM[k][i][j] * qd[k] for k in range(6)), zero) for j in range(6)]
            for i in range(6)]
    N = []
    for i in range(6):
        t = sum((Mdot[i][j] * qd[j] for j in range(6)), zero)
        t -= half * sum((dM[i][j][l] * qd[j] * qd[l] for j in range(6) for l in range(6)), zero)
        N.append(red(t + G[i]))
    return M, C, N, G, V


class _Printer(NumPyPrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "inline": True})


def _horner(terms, syms, first):
    """Greedy multivariate Horner form of ``{exponents: coefficient expr}``.

    Repeatedly factors out a variable: one of ``first`` (indices) while any is present,
    else any; among those the one present in the most monomials (ties: the lowest
    index).  This keeps the number of products close to the number of terms.
    """
    if not terms:
        return sp.S.Zero
    nvars = len(syms)
    counts = [0] * nvars
    for mono in terms:
        for v in range(nvars):
            if mono[v]:
                counts[v] += 1
    best = max(range(nvars), key=lambda v: (counts[v] > 0, v in first, counts[v], -v))
    if counts[best] == 0:  # only the constant monomial is left
        return sp.Add(*terms.values())
    with_v, without_v = {}, {}
    for mono, co in terms.items():
        if mono[best]:
            lowered = mono[:best] + (mono[best] - 1,) + mono[best + 1:]
            with_v[lowered] = co
        else:
            without_v[mono] = co
    inner = _horner(with_v, syms, first)
    return sp.Add(sp.Mul(syms[best], inner), _horner(without_v, syms, first))


class _Lumper:
    """Split polynomials into state monomials times lumped parameter coefficients.

    Every polynomial is ``sum_s coeff_s(params) * s(state)``.  Each distinct coefficient
    polynomial (up to a rational factor) becomes one symbol ``k<i>``, computed once per
    call; the state part is then put in Horner form.
    """

    def __init__(self, ring_, nstate):
        self.nstate = nstate
        self.state_syms = ring_.symbols[:nstate]
        self.param_syms = ring_.symbols[nstate:]
        self.lumps = {}  # normalised coefficient terms -> (symbol, sympy expression)

    def _lump(self, pterms):
        lead = pterms[0][1]
        key = tuple((m, c / lead) for m, c in pterms)
        if key not in self.lumps:
            expr = sp.Add(*[
                sp.Mul(sp.Rational(c.numerator, c.denominator),
                       *[s**e for s, e in zip(self.param_syms, m) if e])
                for m, c in key
            ])
            self.lumps[key] = (sp.Symbol(f"k{len(self.lumps)}"), expr)
        return sp.Rational(lead.numerator, lead.denominator) * self.lumps[key][0]

    def __call__(self, poly):
        split = {}
        for mono, co in poly.terms():
            split.setdefault(mono[:self.nstate], []).append((mono[self.nstate:], co))
        terms = {s: self._lump(pt) for s, pt in split.items()}
        # velocities first: N and C are polynomials of degree <= 2 in them
        first = frozenset(i for i, s in enumerate(self.state_syms) if s.name in QD_NAMES)
        return _horner(terms, self.state_syms, first)


def _reduce(outputs, nstate):
    """Lump the parameter parts and run the two cse passes shared by both emitters.

    Returns ``(lumps, prepl, lump_exprs, repl, reduced)``: the lump symbols with their
    parameter expressions, the parameter cse (replacements, reduced lumps) and the state
    cse (replacements, reduced outputs).
    """
    lumper = _Lumper(outputs[0][1].ring, nstate)
    exprs = [lumper(p) for _, p in outputs]
    lumps = list(lumper.lumps.values())
    # Parameters first (one cse pass), then the state part with the lumps as atoms.
    prepl, lump_exprs = sp.cse([e for _, e in lumps], symbols=sp.numbered_symbols("p"),
                               order="canonical")
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("x"), order="canonical")
    return lumps, prepl, lump_exprs, repl, reduced


def _emit(name, doc, args, outputs, shape, nstate, symmetric=False):
    """Code of one function.

    ``outputs`` is a list of (index, ring polynomial); ``shape`` the trailing output
    shape (``()`` for a scalar quantity); ``nstate`` the number of leading ring
    generators that are state variables (the rest are parameters).
    """
    printer = _Printer()
    lumps, prepl, lump_exprs, repl, reduced = _reduce(outputs, nstate)
    used = set()
    for e in reduced + [e for _, e in repl]:
        used |= e.free_symbols
    lines = [f"def {name}({', '.join(args)}):", f'    """{doc}"""']
    for sym, e in prepl:
        lines.append(f"    {sym} = {printer.doprint(e)}")
    for (sym, _), e in zip(lumps, lump_exprs):
        lines.append(f"    {sym} = {printer.doprint(e)}")
    for cs, sn, ang in TRIG:
        for sym, fn in ((sn, "sin"), (cs, "cos")):
            if sp.Symbol(sym) in used:
                lines.append(f"    {sym} = numpy.{fn}({ang})")
    for sym, e in repl:
        lines.append(f"    {sym} = {printer.doprint(e)}")
    lines.append(
        "    shape = numpy.broadcast_shapes("
        + ", ".join(f"numpy.shape({a})" for a in args) + ")"
    )
    lines.append(f"    out = numpy.zeros(shape + {shape!r})")
    for (idx, _), e in zip(outputs, reduced):
        ix = ", ".join(str(i) for i in idx)
        lhs = f"out[..., {ix}]" if idx else "out[...]"
        lines.append(f"    {lhs} = {printer.doprint(e)}")
        if symmetric and idx[0] != idx[1]:
            lines.append(f"    out[..., {idx[1]}, {idx[0]}] = out[..., {ix}]")
    lines.append("    return out")
    return "\n".join(lines) + "\n"


_HEADER = '''\
# generated by tools/generate_dynamics.py, do not edit
"""Equations of motion of the UAV + 2-link arm + payload, generated symbolically.

Every function takes the coordinates ``z, phi, theta, psi, eps1, eps2`` (m, rad), for
velocity-dependent quantities also ``dz, dphi, dtheta, dpsi, deps1, deps2`` (m/s, rad/s),
and the parameters ``{params}``
(kg, kg m^2, m, m/s^2).  Each argument is a scalar or an array; all arguments broadcast
elementwise and the results have the broadcast shape followed by the quantity's shape.
The public, documented interface is :mod:`aerogs_cli.airframe.dynamics`.
"""

import numpy

__all__ = ["mass_matrix", "coriolis_matrix", "bias_forces", "gravity", "potential_energy"]

Q_NAMES = {q!r}
QD_NAMES = {qd!r}
PARAM_NAMES = {p!r}
'''


def render() -> str:
    """Return the text of ``aerogs_cli/airframe/_generated.py`` (deterministic)."""
    M, C, N, G, V = _derive()
    nstate = 2 * len(TRIG) + 1 + len(QD_NAMES)  # ring generators: trig, z, qd, params
    qa = list(Q_NAMES)
    qda = list(QD_NAMES)
    pa = list(PARAM_NAMES)
    parts = [_HEADER.format(params=", ".join(PARAM_NAMES), q=Q_NAMES, qd=QD_NAMES,
                            p=PARAM_NAMES)]
    m_out = [((i, j), M[i][j]) for i in range(6) for j in range(i, 6) if M[i][j]]
    parts.append(_emit(
        "mass_matrix",
        "Mass matrix M(q), shape (..., 6, 6); from its 21 upper-triangle entries.",
        qa + pa, m_out, (6, 6), nstate, symmetric=True))
    c_out = [((i, j), C[i][j]) for i in range(6) for j in range(6) if C[i][j]]
    parts.append(_emit(
        "coriolis_matrix",
        "Coriolis matrix C(q, qd) from Christoffel symbols, shape (..., 6, 6).",
        qa + qda + pa, c_out, (6, 6), nstate))
    n_out = [((i,), N[i]) for i in range(6) if N[i]]
    parts.append(_emit(
        "bias_forces", "Bias forces N(q, qd) = C(q, qd) qd + G(q), shape (..., 6).",
        qa + qda + pa, n_out, (6,), nstate))
    g_out = [((i,), G[i]) for i in range(6) if G[i]]
    parts.append(_emit(
        "gravity", "Generalised gravity force G(q) = dV/dq, shape (..., 6).",
        qa + pa, g_out, (6,), nstate))
    parts.append(_emit(
        "potential_energy",
        "Potential energy V(q) = g sum_b m_b (height of CoM_b above z = 0), J; shape (...).",
        qa + pa, [((), V)], (), nstate))
    return "\n\n".join(parts)


class _CPrinter(C99CodePrinter):
    """C99 with every literal through ``AG_LIT`` (``double`` or ``float`` builds) and
    integer powers written as products."""

    def _print_Integer(self, expr):
        return f"AG_LIT({int(expr)}.0)"

    def _print_Rational(self, expr):
        return f"AG_LIT({float(expr)!r})"

    def _print_Float(self, expr):
        return f"AG_LIT({float(expr)!r})"

    def _print_Half(self, expr):
        return "AG_LIT(0.5)"

    def _print_One(self, expr):
        return "AG_LIT(1.0)"

    def _print_NegativeOne(self, expr):
        return "-AG_LIT(1.0)"

    def _print_Pow(self, expr):
        b, e = expr.as_base_exp()
        if e.is_Integer and int(e) > 0:
            base = self.parenthesize(b, 100)
            return "(" + "*".join([base] * int(e)) + ")"
        raise ValueError(f"unexpected power {expr}")


def _emit_c(name, doc, inputs, outputs, nstate, out_name, out_len, symmetric=False):
    """C99 code of one generated function (same lumping and cse as :func:`_emit`).

    ``inputs`` maps argument arrays to the ring variables they hold, e.g.
    ``[("q", Q_NAMES), ("p", PARAM_NAMES)]``; outputs are written to ``out_name`` with
    ``out_len`` entries (row-major 6 x 6 for matrices), zeros included.
    """
    printer = _CPrinter()
    lumps, prepl, lump_exprs, repl, reduced = _reduce(outputs, nstate)
    used = set()
    for e in list(reduced) + [e for _, e in repl] + list(lump_exprs) + [e for _, e in prepl]:
        used |= e.free_symbols
    names = {s.name for s in used}
    angle_index = {n: i for i, n in enumerate(Q_NAMES)}
    args = ", ".join(f"const aerogs_real {a}[{len(v)}]" for a, v in inputs)
    lines = [f"/* {doc} */", f"static void {name}({args}, aerogs_real {out_name}[{out_len}])", "{"]
    for a, vars_ in inputs:
        for i, v in enumerate(vars_):
            if v in names:
                lines.append(f"    const aerogs_real {v} = {a}[{i}];")
    for cs, sn, ang in TRIG:
        need_s, need_c = sn in names, cs in names
        if not (need_s or need_c):
            continue
        if ang == "eps1 + eps2":
            arg = "q[4] + q[5]"
        else:
            arg = f"q[{angle_index[ang]}]"
        if need_s:
            lines.append(f"    const aerogs_real {sn} = AG_SIN({arg});")
        if need_c:
            lines.append(f"    const aerogs_real {cs} = AG_COS({arg});")
    for sym, e in prepl:
        lines.append(f"    const aerogs_real {sym} = {printer.doprint(e)};")
    for (sym, _), e in zip(lumps, lump_exprs):
        lines.append(f"    const aerogs_real {sym} = {printer.doprint(e)};")
    for sym, e in repl:
        lines.append(f"    const aerogs_real {sym} = {printer.doprint(e)};")
    written = {}
    for (idx, _), e in zip(outputs, reduced):
        flat = idx[0] * 6 + idx[1] if len(idx) == 2 else idx[0]
        written[flat] = printer.doprint(e)
        if symmetric and idx[0] != idx[1]:
            written[idx[1] * 6 + idx[0]] = f"{out_name}[{flat}]"
    for flat in range(out_len):
        if flat not in written:
            lines.append(f"    {out_name}[{flat}] = AG_LIT(0.0);")
    for flat in sorted(written):
        if not written[flat].startswith(out_name):
            lines.append(f"    {out_name}[{flat}] = {written[flat]};")
    for flat in sorted(written):
        if written[flat].startswith(out_name):
            lines.append(f"    {out_name}[{flat}] = {written[flat]};")
    lines.append("}")
    return "\n".join(lines) + "\n"


_C_HEADER = """\
/* generated by tools/generate_dynamics.py, do not edit */
/* Equations of motion of the UAV + 2-link arm + payload (C99, the twin of
 * aerogs_cli/airframe/_generated.py).  Arguments: q = [z, phi, theta, psi, eps1, eps2]
 * (m, rad), qd its rates (m/s, rad/s), p = [{params}]
 * (kg, kg m^2, m, m/s^2).  Matrices are row-major 6 x 6.  The includer defines
 * aerogs_real, AG_LIT(x), AG_SIN and AG_COS; gravity is always compiled, M and N only
 * with AEROGS_WITH_MASS_BIAS (the flight law needs G alone). */
"""


def render_c() -> str:
    """Return the text of ``aerogs_cli/flight/c/dynamics.inc`` (deterministic)."""
    M, C, N, G, V = _derive()
    nstate = 2 * len(TRIG) + 1 + len(QD_NAMES)
    q_in, qd_in, p_in = ("q", Q_NAMES), ("qd", QD_NAMES), ("p", PARAM_NAMES)
    parts = [_C_HEADER.format(params=", ".join(PARAM_NAMES))]
    g_out = [((i,), G[i]) for i in range(6) if G[i]]
    parts.append(_emit_c("ag_gravity", "Generalised gravity G(q) = dV/dq, N and N m.",
                         [q_in, p_in], g_out, nstate, "G", 6))
    parts.append("#ifdef AEROGS_WITH_MASS_BIAS\n")
    m_out = [((i, j), M[i][j]) for i in range(6) for j in range(i, 6) if M[i][j]]
    parts.append(_emit_c("ag_mass_matrix", "Mass matrix M(q), row-major 6 x 6.",
                         [q_in, p_in], m_out, nstate, "M", 36, symmetric=True))
    n_out = [((i,), N[i]) for i in range(6) if N[i]]
    parts.append(_emit_c("ag_bias_forces", "Bias forces N(q, qd) = C(q, qd) qd + G(q), N and N m.",
                         [q_in, qd_in, p_in], n_out, nstate, "N", 6))
    parts.append("#endif /* AEROGS_WITH_MASS_BIAS */\n")
    return "\n".join(parts)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if a committed file differs from the generated text")
    args = parser.parse_args(argv)
    outputs = ((OUTPUT, render()), (OUTPUT_C, render_c()))
    if args.check:
        stale = [path for path, text in outputs
                 if (path.read_text(encoding="utf-8") if path.exists() else None) != text]
        for path in stale:
            sys.stderr.write(f"{path} is out of date; run python tools/generate_dynamics.py\n")
        return 1 if stale else 0
    for path, text in outputs:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
