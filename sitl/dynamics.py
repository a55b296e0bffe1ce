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

__all__ = ["Dynamics", "make_rotor_loads", "Loads", "State"]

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
