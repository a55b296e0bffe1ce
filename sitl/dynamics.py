"""Rigid-body dynamics of a multirotor: Newton–Euler, quaternion kinematics, fixed-step RK4.

State ``y = (p_w, v_w, q_wb, ω_b)``: position and velocity (m, m/s, NED), attitude (Hamilton,
scalar first, body FRD → NED) and body rates (rad/s, FRD). Equations (the 1.25 kg quad's
equations of motion; the lecture's rigid body; DESIGN.md, Models):

    ṗ = v
    m v̇ = R(q) (F_rotors + F_drag + F_ext)_b + m g,               g = (0, 0, G) NED
    J ω̇ = M_b − ω × Jω + J_R Ω_r (ω × e_z),                      Ω_r = Σ s_i Ω_i
    q̇ = ½ q ⊗ [0, ω]

Rotor gyroscopic term, sign: a rotor spinning counter-clockwise seen from above (s_i = +1)
has angular momentum ``−J_R Ω_i e_z`` in FRD (z points down), so the rotors' momentum is
``h_r = −J_R Ω_r e_z`` and Euler's equation ``J ω̇ + ω × (Jω + h_r) = M`` gives
``+J_R Ω_r (ω × e_z)``. (Papers written in z-up frames show ``−J_r Ω_r (ω × e_z)``; in FRD the
sign flips.) The test suite checks it by conservation of the total angular momentum.

Rotor loads: rotor i at ``r_i`` with thrust direction ``d_i(δ_i)`` and spin s_i produces the body
wrench ``k_T Ω_i² [d_i; r_i × d_i − s_i (k_Q/k_T) d_i]``, the columns of
``Airframe.wrench_matrix``. Since ``d_i(δ) = d_i(0) cos δ + d_i(π/2) sin δ``, each column is
``cos δ W_i(0) + sin δ W_i(π/2)``: both are precomputed, and ``rotor_loads`` is generated
once per airframe as straight-line Python with the coefficients as literals (no loop, no
indexing), which is what keeps the 1 kHz step cheap for any rotor count.

Drag (sitl/aero.py) is evaluated in every RK4 stage on the air-relative velocity.

Integration: classic RK4 with the inputs held over the step (zero-order hold); the caller
passes the rotor loads at the four stage points (rotor speeds move within the step: their lag
is integrated alongside, see sitl/motors.py). The quaternion is renormalised after each step.
All arithmetic is on plain floats, unrolled, constants bound in the closure.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from mavhil.airframe import G, Airframe
from sitl.aero import Aero
from sitl.jit import compile_flight

__all__ = ["Dynamics", "make_rotor_loads", "make_flight", "Loads", "State"]

State = tuple[float, ...]  # (px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz)
# F_b (N), M_b (N·m), Ω_r = Σ s_i Ω_i, Ω_Σ = Σ Ω_i, Σ Ω_i³ (for the rotors' power k_Q Σ Ω³)
Loads = tuple[float, float, float, float, float, float, float, float, float]


def make_rotor_loads(airframe: Airframe) -> Callable[[Sequence[float], Sequence[float]], Loads]:
    """Build ``loads(speeds, tilts) -> (Fx, Fy, Fz, Mx, My, Mz, Ω_r, Ω_Σ, Σ Ω³)``.

    Forces (N) and moments (N·m) in body FRD from rotor speeds (rad/s) and tilt angles (rad);
    ``Ω_r = Σ s_i Ω_i`` (rad/s, spin-signed), ``Ω_Σ = Σ Ω_i`` and ``Σ Ω_i³`` (rad³/s³).
    Consistent with    ``airframe.wrench_matrix(tilts) @ (k_T Ω²)`` by construction.
    """
    n = airframe.n_rotors
    w0 = airframe.wrench_matrix(np.zeros(n)) * airframe.k_T
    # W(π/2) = cos(π/2) W(0) + W1: remove the 6e-17 cos(π/2) residue, and rounding dust
    w1 = airframe.wrench_matrix(np.full(n, math.pi / 2)) * airframe.k_T
    w1 -= math.cos(math.pi / 2) * w0
    dust = 1e-12 * max(np.abs(w0).max(), np.abs(w1).max())
    w0[np.abs(w0) < dust] = 0.0
    w1[np.abs(w1) < dust] = 0.0
    tilting = [r.tilt_axis is not None for r in airframe.rotors]
    lines = ["def rotor_loads(speeds, tilts):"]
    lines.append(f"    {', '.join(f'o{i}' for i in range(n))}{',' if n == 1 else ''} = speeds")
    for i in range(n):
        lines.append(f"    t{i} = o{i} * o{i}")
        if tilting[i]:
            lines.append(f"    c{i} = cos(tilts[{i}]); s{i} = sin(tilts[{i}])")
    outputs = []
    for k in range(6):
        terms = []
        for i in range(n):
            a, b = float(w0[k, i]), float(w1[k, i])
            if tilting[i]:
                parts = [f"{a!r} * c{i}" if a != 0.0 else "", f"{b!r} * s{i}" if b != 0.0 else ""]
                parts = [p for p in parts if p]
                if parts:
                    terms.append(f"t{i} * ({' + '.join(parts)})")
            elif a != 0.0:
                terms.append(f"{a!r} * t{i}")
        outputs.append(" + ".join(terms) if terms else "0.0")
    wr = [f"o{i}" if r.spin > 0 else f"-o{i}" for i, r in enumerate(airframe.rotors) if r.spin]
    outputs.append(" + ".join(wr) if wr else "0.0")
    outputs.append(" + ".join(f"o{i}" for i in range(n)))
    outputs.append(" + ".join(f"t{i} * o{i}" for i in range(n)))
    lines.append("    return (" + ",\n            ".join(outputs) + ")")
    source = "\n".join(lines)
    namespace = {"cos": math.cos, "sin": math.sin}
    exec(compile(source, f"<rotor_loads {airframe.name}>", "exec"), namespace)
    fn = namespace["rotor_loads"]
    fn.source = source
    return fn


class Dynamics:
    """The rigid body of one airframe: ``step(y, l1, l2, l3, l4, wind_w, h) -> (y_next, a_w)``.

    ``l1 … l4``: the ``Loads`` at the RK4 stage points t, t+h/2, t+h/2, t+h; ``wind_w``: air
    velocity (m/s, NED) held over the step; ``h`` the step (s); ``a_w``: the mean kinematic
    acceleration over the step, ``(v_next − v) / h`` (m/s², NED), which is also what an
    integrating accelerometer sees. ``rotor_gyro=False`` drops the rotor gyroscopic term.
    ``step`` is generated from ``_STAGE`` with this airframe's constants as literals and
    zero terms dropped (``step.source`` shows it).
    """

    def __init__(self, airframe: Airframe, *, rotor_gyro: bool = True):
        self.airframe = airframe
        self.rotor_gyro = rotor_gyro
        self.aero = Aero(airframe.drag)
        self.rotor_loads = make_rotor_loads(airframe)
        self.step = _make_step(airframe, self.aero, airframe.J_R if rotor_gyro else 0.0)


# One RK4 stage: the derivative at the stage state (sv*, sq*, sw*) with loads l{k}, written
# with the fewest float operations (R(q) with doubled components; constants pre-divided;
# aq = 2 q̇ = q ⊗ [0, ω], its ½ folded into the stage and final coefficients).
_STAGE = """\
    fx, fy, fz, mx, my, mz, wr, osum, _ = l{k}
    x2 = sqx + sqx; y2 = sqy + sqy; z2 = sqz + sqz
    xx = sqx * x2; yy = sqy * y2; zz = sqz * z2
    xy = sqx * y2; xz = sqx * z2; yz = sqy * z2
    wx = sqw * x2; wy = sqw * y2; wz = sqw * z2
    r00 = 1.0 - yy - zz; r01 = xy - wz; r02 = xz + wy
    r10 = xy + wz; r11 = 1.0 - xx - zz; r12 = yz - wx
    r20 = xz - wy; r21 = yz + wx; r22 = 1.0 - xx - yy
{drag}\
    av{k}x = (r00 * fx + r01 * fy + r02 * fz) * {im}
    av{k}y = (r10 * fx + r11 * fy + r12 * fz) * {im}
    av{k}z = (r20 * fx + r21 * fy + r22 * fz) * {im} + {g}
    aw{k}x = mx * {ijx}{gyro_x}
    aw{k}y = my * {ijy}{gyro_y}
    aw{k}z = mz * {ijz}{gyro_z}
    aq{k}w = -(sqx * swx + sqy * swy + sqz * swz)
    aq{k}x = sqw * swx + sqy * swz - sqz * swy
    aq{k}y = sqw * swy + sqz * swx - sqx * swz
    aq{k}z = sqw * swz + sqx * swy - sqy * swx
"""

_NEXT = """\
    svx = vx + {c} * av{k}x; svy = vy + {c} * av{k}y; svz = vz + {c} * av{k}z
    sqw = qw + {cq} * aq{k}w; sqx = qx + {cq} * aq{k}x
    sqy = qy + {cq} * aq{k}y; sqz = qz + {cq} * aq{k}z
    swx = wx_ + {c} * aw{k}x; swy = wy_ + {c} * aw{k}y; swz = wz_ + {c} * aw{k}z
"""


def _make_step(airframe: Airframe, aero: Aero, j_r: float):
    jx, jy, jz = airframe.inertia
    lin, quad, kd = aero.linear, aero.quad, aero.rotor
    # ω × Jω = ((Jz − Jy) wy wz, (Jx − Jz) wz wx, (Jy − Jx) wx wy);
    # rotor gyro + J_R Ω_r (ω × e_z) = J_R Ω_r (wy, −wx, 0)
    kx, ky, kz = (jz - jy) / jx, (jx - jz) / jy, (jy - jx) / jz

    def term(coef: float, expr: str, sign: str = "-") -> str:
        if coef == 0.0:
            return ""
        if coef < 0.0:
            coef, sign = -coef, "+" if sign == "-" else "-"
        return f" {sign} {coef!r} * {expr}"

    drag = ""
    if any(lin) or any(quad) or kd:
        drag = ("    ex = svx - nx; ey = svy - ny; ez = svz - nz\n"
                "    ux = r00 * ex + r10 * ey + r20 * ez\n"
                "    uy = r01 * ex + r11 * ey + r21 * ez\n"
                "    uz = r02 * ex + r12 * ey + r22 * ez\n")
        for axis, u in enumerate(("ux", "uy", "uz")):
            parts = []
            if lin[axis]:
                parts.append(repr(lin[axis]))
            if quad[axis]:
                parts.append(f"{quad[axis]!r} * ({u} if {u} > 0.0 else -{u})")
            if kd and axis < 2:
                parts.append(f"{kd!r} * osum")
            if parts:
                drag += f"    f{'xyz'[axis]} = f{'xyz'[axis]} - ({' + '.join(parts)}) * {u}\n"
    consts = dict(
        drag=drag, im=repr(1.0 / airframe.mass), g=repr(G),
        ijx=repr(1.0 / jx), ijy=repr(1.0 / jy), ijz=repr(1.0 / jz),
        gyro_x=term(kx, "swy * swz") + term(j_r / jx, "wr * swy", "+"),
        gyro_y=term(ky, "swz * swx") + term(j_r / jy, "wr * swx", "-"),
        gyro_z=term(kz, "swx * swy"),
    )
    lines = ["def step(y, l1, l2, l3, l4, wind_w, h):",
             "    px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx_, wy_, wz_ = y",
             "    nx, ny, nz = wind_w",
             "    h2 = 0.5 * h",
             "    h4 = 0.25 * h",
             "    svx, svy, svz, sqw, sqx, sqy, sqz, swx, swy, swz = "
             "vx, vy, vz, qw, qx, qy, qz, wx_, wy_, wz_"]
    for k in (1, 2, 3, 4):
        lines.append(_STAGE.format(k=k, **consts).rstrip("\n"))
        if k < 4:
            lines.append(_NEXT.format(k=k, c="h2" if k < 3 else "h",
                                      cq="h4" if k < 3 else "h2").rstrip("\n"))
    sixth = repr(1.0 / 6.0)
    lines.append("    hh = h * h * " + sixth)
    for s in ("v{}x", "v{}y", "v{}z", "q{}w", "q{}x", "q{}y", "q{}z", "w{}x", "w{}y", "w{}z"):
        a = ["a" + s.format(k) for k in (1, 2, 3, 4)]
        lines.append(f"    d{s.format('')} = ({a[0]} + {a[3]} + 2.0 * ({a[1]} + {a[2]})) * {sixth}")
    lines += [
        "    qw = qw + h2 * dqw; qx = qx + h2 * dqx; qy = qy + h2 * dqy; qz = qz + h2 * dqz",
        "    s = 1.0 / sqrt(qw * qw + qx * qx + qy * qy + qz * qz)",
        "    return ((px + h * vx + hh * (av1x + av2x + av3x),",
        "             py + h * vy + hh * (av1y + av2y + av3y),",
        "             pz + h * vz + hh * (av1z + av2z + av3z),",
        "             vx + h * dvx, vy + h * dvy, vz + h * dvz,",
        "             qw * s, qx * s, qy * s, qz * s,",
        "             wx_ + h * dwx, wy_ + h * dwy, wz_ + h * dwz),",
        "            (dvx, dvy, dvz))",
    ]
    source = "\n".join(lines) + "\n"
    namespace = {"sqrt": math.sqrt}
    exec(compile(source, f"<rk4 step {airframe.name}>", "exec"), namespace)
    fn = namespace["step"]
    fn.source = source
    return fn


# ---------------------------------------------------------------------- the fused flight loop


def _signed(coef: float, expr: str) -> str:
    """`` + c * expr`` or `` - |c| * expr`` ('' when c is 0)."""
    if coef == 0.0:
        return ""
    return f" + {coef!r} * {expr}" if coef > 0.0 else f" - {-coef!r} * {expr}"


def _combination(coefs: Sequence[float], names: Sequence[str]) -> str | None:
    """``Σ c_i name_i`` with equal |c_i| factored out (``c * (t0 - t1 + t2)``); None if all 0."""
    groups: dict[float, list[str]] = {}
    for c, name in zip(coefs, names):
        if c != 0.0:
            groups.setdefault(abs(c), []).append(("+ " if c > 0.0 else "- ") + name)
    if not groups:
        return None
    out = []
    for mag, items in groups.items():
        inner = " ".join(items)
        inner = inner[2:] if inner.startswith("+ ") else "-" + inner[2:]
        out.append(f"({inner})" if mag == 1.0 else f"{mag!r} * ({inner})")
    return " + ".join(out)


def make_flight(airframe: Airframe, h: float, *, rotor_gyro: bool = True,
                wind_w: Sequence[float] = (0.0, 0.0, 0.0), sums: bool = True,
                segment: Callable | None = None, compiled: bool = True):
    """Build ``run(n, y, omega, base, soc, v, lo, hi, oa, ob)``: up to n whole physics steps of
    ``h`` seconds of an airborne vehicle with fixed (untilted) rotors, open-loop motors, held
    commands, a steady wind ``wind_w`` and no disturbance, fused in one generated function.

    Per step, the same model as ``Plant.step`` along its general path:

    - rotor speeds, exactly (sitl/motors.py): ``Ω(t+s) = e(s) Ω + (1 − e(s)) (V/V_nom) base``
      at s = h/2 and h, with V the battery voltage at the step's start and ``base`` the open-loop
      targets at V_nom (``Motors._base``);
    - the rotor loads at t, t+h/2, t+h (``make_rotor_loads``, with 1/m, J⁻¹ and the drag
      coefficients folded into the literals; the end loads are the next step's start loads);
    - one RK4 step of the rigid body (the equations of ``Dynamics``), quaternion renormalised;
    - the battery (sitl/battery.py): ``V = (OCV + √(OCV² − 4 R P)) / 2``, ``I = (OCV − V)/R``,
      ``soc −= I h / (3.6 C)``, with ``P = (k_Q/η) Σ Ω³`` at the end speeds, and the OCV
      curve's linear piece ``oa + ob soc`` on ``[lo, hi)`` (``segment(soc)`` gives another);
    - ``sums``: the running sums of ω_b, f_b = R(q)ᵀ(a_w − g) and Ω_i over the steps (what
      ``SensorSuite.accumulate`` adds up), and the last step's f_b.

    It stops early after a step that ends below the ground (z > 0), *before* adding that step
    to the sums (the caller puts the vehicle at rest, then accounts for it). Returns
    ``(k, y, omega, a_w, soc, v, i, lo, hi, oa, ob, touched, sums)`` with k the steps run,
    ``a_w`` the last step's mean acceleration (m/s², NED) and ``sums`` the tuple
    ``(Σω (3), Σf (3), ΣΩ (n), f_b (3))`` or None. ``run.source`` shows the code.

    ``compiled`` (and a ``segment``): the same source compiled by numba, cached on disk
    (sitl/jit.py: the same results bit for bit, ~50× faster); the Python function when numba
    is not there or ``MAVHIL_JIT=0``.
    """
    if airframe.tilting:
        raise ValueError("make_flight: fixed rotors only (the tilting path is Plant.step)")
    n = airframe.n_rotors
    m = airframe.mass
    jx, jy, jz = airframe.inertia
    j_r = airframe.J_R if rotor_gyro else 0.0
    aero = Aero(airframe.drag)
    w0 = airframe.wrench_matrix(np.zeros(n)) * airframe.k_T
    dust = 1e-12 * np.abs(w0).max()
    w0[np.abs(w0) < dust] = 0.0
    # every derivative of v and ω comes out multiplied by c = h/2 (the RK4 half step), so
    # the stage points are y + K1, y + K2, y + 2 K3 with no further multiplication
    c = 0.5 * h
    scale = (c / m, c / m, c / m, c / jx, c / jy, c / jz)
    coefs = [[float(w0[k, i]) * scale[k] for i in range(n)] for k in range(6)]
    tau = airframe.motor.tau
    eh, ef = math.exp(-0.5 * h / tau), math.exp(-h / tau)
    vn = airframe.battery.nominal_v
    bat = airframe.battery
    r_int = bat.r_internal
    per_c = 1.0 / (3.6 * bat.capacity_mah)
    p_coef = airframe.k_Q / bat.efficiency
    lin = [c * x / m for x in aero.linear]
    quad = [c * x / m for x in aero.quad]
    kd = c * aero.rotor / m
    kx, ky, kz = c * (jz - jy) / jx, c * (jx - jz) / jy, c * (jy - jx) / jz
    gxc, gyc = c * j_r / jx, c * j_r / jy
    spins = [r.spin for r in airframe.rotors]
    nw = [float(x) for x in wind_w]
    o = [f"o{i}" for i in range(n)]
    tup = lambda names: ", ".join(names) + ("," if len(names) == 1 else "")  # noqa: E731

    def loads(p: str, speeds: list[str], cubes: bool = False) -> list[str]:
        """Lines for the loads at one stage point p (names f?p, m?p, g?p, d?p, cubes)."""
        out = [f"    {'; '.join(f'q{i}{p} = {s} * {s}' for i, s in enumerate(speeds))}"]
        sq = [f"q{i}{p}" for i in range(n)]
        for k, name in enumerate(("fx", "fy", "fz", "mx", "my", "mz")):
            expr = _combination(coefs[k], sq)
            if expr is not None:
                out.append(f"    {name}{p} = {expr}")
        if j_r and (gxc or gyc):
            wr = _combination([float(s) for s in spins], speeds) or "0.0"
            out.append(f"    wr{p} = {wr}")
            if gxc:
                out.append(f"    gx{p} = {gxc!r} * wr{p}")
            if gyc:
                out.append(f"    gy{p} = gx{p}" if gyc == gxc else f"    gy{p} = {gyc!r} * wr{p}")
        if kd:
            out.append(f"    os{p} = {' + '.join(speeds)}")
            for axis in (0, 1):
                ax = "xy"[axis]
                if axis == 1 and lin[1] == lin[0]:
                    out.append(f"    dy{p} = dx{p}")
                else:
                    out.append(f"    d{ax}{p} = {lin[axis]!r} + {kd!r} * os{p}"
                               if lin[axis] else f"    d{ax}{p} = {kd!r} * os{p}")
        if cubes:
            out.append(f"    cubes = {' + '.join(f'{sq[i]} * {speeds[i]}' for i in range(n))}")
        return out

    have = {name: any(c != 0.0 for c in coefs[k])
            for k, name in enumerate(("fx", "fy", "fz", "mx", "my", "mz"))}
    gyro_x, gyro_y = bool(j_r and gxc), bool(j_r and gyc)

    def rot(q: tuple[str, str, str, str]) -> list[str]:
        w, x, y, z = q
        return [f"    x2 = {x} + {x}; y2 = {y} + {y}; z2 = {z} + {z}",
                f"    xx = {x} * x2; yy = {y} * y2; zz = {z} * z2",
                f"    xy = {x} * y2; xz = {x} * z2; yz = {y} * z2",
                f"    wx = {w} * x2; wy = {w} * y2; wz = {w} * z2",
                "    r00 = 1.0 - yy - zz; r01 = xy - wz; r02 = xz + wy",
                "    r10 = xy + wz; r11 = 1.0 - xx - zz; r12 = yz - wx",
                "    r20 = xz - wy; r21 = yz + wx; r22 = 1.0 - xx - yy"]

    def stage(k: int, p: str, v: tuple, q: tuple, w: tuple, with_rot: bool) -> list[str]:
        """Derivatives av{k}, aw{k}, aq{k} (aq = 2 q̇) at the stage state with loads p."""
        out = rot(q) if with_rot else []
        vx, vy, vz = v
        qw, qx, qy, qz = q
        wx, wy, wz = w
        ex, ey, ez = [f"{s} - {c!r}" if c else s for s, c in zip(v, nw)]
        if any(nw):
            out.append(f"    ex = {ex}; ey = {ey}; ez = {ez}")
            ex, ey, ez = "ex", "ey", "ez"
        acc = []
        for axis in range(3):
            a = "xyz"[axis]
            u = f"u{a}"
            out.append(f"    {u} = r0{axis} * {ex} + r1{axis} * {ey} + r2{axis} * {ez}")
            parts = []
            if axis < 2 and kd:
                parts.append(f"d{a}{p}")
            elif lin[axis]:
                parts.append(repr(lin[axis]))
            if quad[axis]:
                parts.append(f"{quad[axis]!r} * ({u} if {u} > 0.0 else -{u})")
            force = f"f{a}{p}" if have[f"f{a}"] else ""
            if parts:
                drag = f"({' + '.join(parts)}) * {u}"
                out.append(f"    a{a} = {force} - {drag}" if force else f"    a{a} = -{drag}")
                acc.append(f"a{a}")
            else:
                acc.append(force)
        for row in range(3):
            terms = [f"r{row}{c} * {acc[c]}" for c in range(3) if acc[c]]
            expr = " + ".join(terms) if terms else "0.0"
            out.append(f"    av{k}{'xyz'[row]} = {expr}" + (f" + {c * G!r}" if row == 2 else ""))
        mx = f"mx{p}" if have["mx"] else "0.0"
        my = f"my{p}" if have["my"] else "0.0"
        mz = f"mz{p}" if have["mz"] else "0.0"
        if gyro_x:
            out.append(f"    aw{k}x = {mx} + {wy} * (gx{p}{_signed(-kx, wz)})")
        else:
            out.append(f"    aw{k}x = {mx}{_signed(-kx, f'{wy} * {wz}')}")
        if gyro_y:
            out.append(f"    aw{k}y = {my} - {wx} * (gy{p}{_signed(ky, wz)})")
        else:
            out.append(f"    aw{k}y = {my}{_signed(-ky, f'{wz} * {wx}')}")
        out.append(f"    aw{k}z = {mz}{_signed(-kz, f'{wx} * {wy}')}")
        out += [f"    aq{k}w = -({qx} * {wx} + {qy} * {wy} + {qz} * {wz})",
                f"    aq{k}x = {qw} * {wx} + {qy} * {wz} - {qz} * {wy}",
                f"    aq{k}y = {qw} * {wy} + {qz} * {wx} - {qx} * {wz}",
                f"    aq{k}z = {qw} * {wz} + {qx} * {wy} - {qy} * {wx}"]
        return out

    def nxt(k: int, c: str, cq: str) -> list[str]:
        return [f"    svx = vx + {c}av{k}x; svy = vy + {c}av{k}y; svz = vz + {c}av{k}z",
                f"    sqw = qw + {cq} * aq{k}w; sqx = qx + {cq} * aq{k}x",
                f"    sqy = qy + {cq} * aq{k}y; sqz = qz + {cq} * aq{k}z",
                f"    swx = wx_ + {c}aw{k}x; swy = wy_ + {c}aw{k}y; swz = wz_ + {c}aw{k}z"]

    h2, h4 = 0.5 * h, 0.25 * h
    S = (("svx", "svy", "svz"), ("sqw", "sqx", "sqy", "sqz"), ("swx", "swy", "swz"))
    Y = (("vx", "vy", "vz"), ("qw", "qx", "qy", "qz"), ("wx_", "wy_", "wz_"))
    load_names = [f"{a}{{p}}" for a, ok in
                  (("fx", have["fx"]), ("fy", have["fy"]), ("fz", have["fz"]),
                   ("mx", have["mx"]), ("my", have["my"]), ("mz", have["mz"]),
                   ("gx", gyro_x), ("gy", gyro_y), ("dx", bool(kd)), ("dy", bool(kd))) if ok]
    L: list[str] = [
        "def run(n, y, omega, base, soc, v, lo, hi, oa, ob):",
        "    px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx_, wy_, wz_ = y",
        f"    {tup(o)} = omega",
        f"    {tup([f'b{i}' for i in range(n)])} = base",
        "    i = 0.0",
    ]
    if sums:
        L.append("    gwx = gwy = gwz = gfx = gfy = gfz = fbx = fby = fbz = 0.0")
        L.append(f"    {' = '.join(f'so{i}' for i in range(n))} = 0.0")
    L += loads("S", o)
    L += rot(("qw", "qx", "qy", "qz"))
    L += ["    touched = False", "    k = 0", "    while k < n:"]
    body: list[str] = [
        "    k += 1",
        f"    r = v / {vn!r}",
        f"    ch = r - r * {eh!r}; cf = r - r * {ef!r}",
        "    " + "; ".join(f"h{i} = o{i} * {eh!r} + b{i} * ch" for i in range(n)),
        "    " + "; ".join(f"e{i} = o{i} * {ef!r} + b{i} * cf" for i in range(n)),
    ]
    body += loads("M", [f"h{i}" for i in range(n)])
    body += loads("E", [f"e{i}" for i in range(n)], cubes=True)
    body += stage(1, "S", *Y, with_rot=False)
    body += nxt(1, "", repr(h4))
    body += stage(2, "M", *S, with_rot=True)
    body += nxt(2, "", repr(h4))
    body += stage(3, "M", *S, with_rot=True)
    body += nxt(3, "2.0 * ", repr(h2))
    body += stage(4, "E", *S, with_rot=True)
    third = repr(1.0 / 3.0)
    body += [f"    s{a} = av1{a} + av4{a} + 2.0 * (av2{a} + av3{a})" for a in "xyz"]
    body += [f"    p{a} = p{a} + {h!r} * v{a} + {h / 3.0!r} * (av1{a} + av2{a} + av3{a})"
             for a in "xyz"]
    body += [f"    v{a} = v{a} + {third} * s{a}" for a in "xyz"]
    if sums:  # the step's mean acceleration (v_next − v) / h
        body += [f"    dv{a} = s{a} * {1.0 / (6.0 * c)!r}" for a in "xyz"]
    for a in "wxyz":
        body.append(f"    q{a} = q{a} + {h / 12.0!r} * (aq1{a} + aq4{a} + 2.0 * (aq2{a} + aq3{a}))")
    for a in "xyz":
        body.append(f"    w{a}_ = w{a}_ + {third} * (aw1{a} + aw4{a} + 2.0 * (aw2{a} + aw3{a}))")
    body += [
        "    s = 1.0 / hypot(qw, qx, qy, qz)",
        "    qw = qw * s; qx = qx * s; qy = qy * s; qz = qz * s",
        f"    {tup(o)} = {tup([f'e{i}' for i in range(n)])}",
    ]
    if load_names:
        body.append(f"    {', '.join(x.format(p='S') for x in load_names)} = "
                    f"{', '.join(x.format(p='E') for x in load_names)}")
    # the battery delivers the rotors' power at the end speeds (Battery.update)
    body += ["    if not lo <= soc < hi:",
             "        lo, hi, oa, ob = segment(soc)",
             "    ocv = oa + ob * soc",
             f"    power = {p_coef!r} * cubes",
             "    if power <= 0.0:",
             "        v = ocv; i = 0.0"]
    if r_int == 0.0:
        body += ["    else:", "        v = ocv; i = power / ocv"]
    else:
        body += ["    else:",
                 f"        disc = ocv * ocv - {4.0 * r_int!r} * power",
                 "        v = 0.5 * (ocv + sqrt(disc)) if disc > 0.0 else 0.5 * ocv",
                 f"        i = (ocv - v) / {r_int!r}"]
    body += [f"    soc = soc - i * {h!r} * {per_c!r}",
             "    if soc < 0.0:",
             "        soc = 0.0",
             "    if pz > 0.0:",
             "        touched = True",
             "        break"]
    body += rot(("qw", "qx", "qy", "qz"))
    if sums:
        body += [f"    az = dvz - {G!r}",
                 "    fbx = r00 * dvx + r10 * dvy + r20 * az",
                 "    fby = r01 * dvx + r11 * dvy + r21 * az",
                 "    fbz = r02 * dvx + r12 * dvy + r22 * az",
                 "    gwx += wx_; gwy += wy_; gwz += wz_; gfx += fbx; gfy += fby; gfz += fbz",
                 "    " + "; ".join(f"so{i} += o{i}" for i in range(n))]
    L += ["    " + line for line in body]
    ret_sums = (f"(gwx, gwy, gwz, gfx, gfy, gfz, {', '.join(f'so{i}' for i in range(n))}, "
                "fbx, fby, fbz)") if sums else "None"
    if not sums:
        L += [f"    dv{a} = s{a} * {1.0 / (6.0 * c)!r}" for a in "xyz"]
    L += ["    return (k, (px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx_, wy_, wz_),",
          f"            ({tup(o)}), (dvx, dvy, dvz), soc, v, i, lo, hi, oa, ob, touched,",
          f"            {ret_sums})"]
    source = "\n".join(L) + "\n"
    namespace = {"sqrt": math.sqrt, "hypot": math.hypot, "segment": segment}
    exec(compile(source, f"<flight {airframe.name}>", "exec"), namespace)
    fn = namespace["run"]
    fn.source = source
    fast = compile_flight(source, segment, n) if compiled else None
    return fast if fast is not None else fn
