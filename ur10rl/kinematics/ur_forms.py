"""The UR kinematics as linear forms in a few trigonometric monomials (built once, in Python).

In the *arm plane frame* (the Base frame turned by q1 about z), every entry of the tool0 pose and
of the geometric Jacobian is a linear combination, with coefficients made of DH lengths, of the 23
monomials in ``MONOMIALS`` (products of sines and cosines of q2, q2+q3, q2+q3+q4, q5, q6).
Turning into the Base frame multiplies the x/y rows by cos q1 and sin q1. So the whole chain is
one small matrix product: ``[m, cos(q1) m, sin(q1) m] @ W``. Derivation (standard DH,
A_i = Rz Tz Tx Rx, joints 2-4 about the plane frame's -y axis):

    elbow e = (a2 c2, 0, d1 + a2 s2), wrist 1 w = e + a3 (c23, 0, s23), wrist 2 o4 = w + (0, -d4, 0)
    tool axis z5 = (-s5 c234, -c5, -s5 s234), p = o4 + d5 (s234, 0, -c234) + d6 z5
    Jacobian columns v_i = z_{i-1} x (p - o_{i-1}), omega_i = z_{i-1}; x6 = c6 x5 + s6 y5, y6 = c6 y5 - s6 x5
"""

from __future__ import annotations

Form = dict[str, float]

# trigonometric rows, in the order the module stacks them: 1, cos(ANGLES), sin(ANGLES)
ANGLES = ("q1", "q2", "q23", "q234", "q5", "q6", "q3")
TRIG = ("1", *(f"c{a[1:]}" for a in ANGLES), *(f"s{a[1:]}" for a in ANGLES))
MONOMIALS: tuple[tuple[str, ...], ...] = (
    ("1",), ("c2",), ("s2",), ("c23",), ("s23",), ("c234",), ("s234",), ("c5",), ("s5",),
    ("s5", "c234"), ("s5", "s234"), ("c5", "c234"), ("c5", "s234"),
    ("c6", "c5", "c234"), ("c6", "s5"), ("c6", "c5", "s234"), ("s6", "s234"), ("s6", "c234"),
    ("s6", "c5", "c234"), ("s6", "s5"), ("s6", "c5", "s234"), ("c6", "s234"), ("c6", "c234"),
)  # fmt: skip
_KEYS = ["*".join(m) for m in MONOMIALS]


def _f(**terms: float) -> Form:
    return {"*".join(k.split("_")): v for k, v in terms.items() if v != 0.0}


def _add(*forms: Form) -> Form:
    out: Form = {}
    for form in forms:
        for k, v in form.items():
            out[k] = out.get(k, 0.0) + v
    return out


def _neg(form: Form) -> Form:
    return {k: -v for k, v in form.items()}


def plane_forms(d: tuple[float, ...], a: tuple[float, ...]) -> dict[str, list[Form]]:
    """Plane-frame linear forms in ``MONOMIALS``.

    Returns rotation R (9, row-major), position p (3), Jacobian J (36, row-major) and the shoulder
    factor g = a2 c2 + a3 c23 + d5 s234 (1).
    """
    d1, d4, d5, d6, a2, a3 = d[0], d[3], d[4], d[5], a[1], a[2]
    one, zero = _f(**{"1": 1.0}), {}
    ex, ez = _f(c2=a2), _f(**{"1": d1}, s2=a2)
    wx, wz = _add(ex, _f(c23=a3)), _add(ez, _f(s23=a3))
    z5 = [_f(s5_c234=-1.0), _f(c5=-1.0), _f(s5_s234=-1.0)]
    rx, ry, rz = _f(s234=d5, s5_c234=-d6), _f(c5=-d6), _f(c234=-d5, s5_s234=-d6)
    px, py, pz = _add(wx, rx), _add(ry, _f(**{"1": -d4})), _add(wz, rz)
    x6 = [_f(c6_c5_c234=1.0, s6_s234=-1.0), _f(c6_s5=-1.0), _f(c6_c5_s234=1.0, s6_c234=1.0)]
    y6 = [_f(c6_s234=-1.0, s6_c5_c234=-1.0), _f(s6_s5=1.0), _f(c6_c234=1.0, s6_c5_s234=-1.0)]
    rot = [x6[0], y6[0], z5[0], x6[1], y6[1], z5[1], x6[2], y6[2], z5[2]]
    # c234 ry, -(c234 rx + s234 rz) = d6 s5 and s234 ry for joint 5 (uses c^2 + s^2 = 1)
    d1_pz = _add(_f(**{"1": d1}), _neg(pz))
    jac = [
        _neg(py), d1_pz, _add(ez, _neg(pz)), _add(wz, _neg(pz)), _f(c5_c234=-d6), zero,
        px, zero, zero, zero, _f(s5=d6), zero,
        zero, px, _add(px, _neg(ex)), _add(px, _neg(wx)), _f(c5_s234=-d6), zero,
        zero, zero, zero, zero, _f(s234=1.0), z5[0],
        zero, _neg(one), _neg(one), _neg(one), zero, z5[1],
        one, zero, zero, zero, _f(c234=-1.0), z5[2],
    ]  # fmt: skip
    shoulder = _f(c2=a2, c23=a3, s234=d5)
    return {"rot": rot, "pos": [px, py, pz], "jac": jac, "shoulder": [shoulder]}


def matrix(forms: list[Form]) -> list[list[float]]:
    """Coefficient matrix (len(MONOMIALS), len(forms)) of a list of linear forms."""
    for form in forms:
        unknown = set(form) - set(_KEYS)
        if unknown:
            raise ValueError(f"monomials {sorted(unknown)} are not in the basis")
    return [[form.get(k, 0.0) for form in forms] for k in _KEYS]


def base_matrix(d: tuple[float, ...], a: tuple[float, ...]) -> list[list[float]]:
    """W (3 K, 52) with ``[m, c1 m, s1 m] @ W`` = [tool0 pose (16) | Jacobian (36)], Base frame."""
    forms = plane_forms(d, a)
    rot, pos, jac = forms["rot"], forms["pos"], forms["jac"]
    k = len(MONOMIALS)
    zero_col = [0.0] * k
    columns: list[list[float]] = []  # each column: coefficients on m, c1 m, s1 m

    def turned(x: Form, y: Form, row: int) -> list[float]:
        mx, my = (matrix([x])[i][0] for i in range(k)), (matrix([y])[i][0] for i in range(k))
        mx, my = list(mx), list(my)
        if row == 0:  # c1 X - s1 Y
            return zero_col + mx + [-v for v in my]
        return zero_col + my + mx  # s1 X + c1 Y

    def plain(z: Form) -> list[float]:
        return [row[0] for row in matrix([z])] + zero_col + zero_col

    for r in range(3):
        for c in range(4):
            x = rot[c] if c < 3 else pos[0]
            y = rot[3 + c] if c < 3 else pos[1]
            z = rot[6 + c] if c < 3 else pos[2]
            columns.append(turned(x, y, r) if r < 2 else plain(z))
    columns += [plain({}), plain({}), plain({}), plain({"1": 1.0})]
    for r in range(6):
        for c in range(6):
            if r % 3 < 2:
                block = 0 if r < 3 else 3
                columns.append(turned(jac[6 * block + c], jac[6 * (block + 1) + c], r % 3))
            else:
                columns.append(plain(jac[6 * r + c]))
    return [list(row) for row in zip(*columns, strict=True)]
