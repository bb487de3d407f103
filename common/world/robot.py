"""The robot's exact arithmetic beyond the spec's lattice: headings, directions, noise.

Everything here is written out operation by operation (docs/robot-world.md, "The robot
as settings" and "Noise"), so that another implementation, and the controllers that
`islandgp export` writes, can match it bit for bit without relying on a libm:

- `norm_angle(a)`: an angle in degrees brought into [0, 360) with `fmod` (exact);
- `direction(phi)`: the unit vector of an absolute angle: the spec's table when phi is
  a multiple of 30 degrees, else a fixed polynomial sine and cosine (no `math.sin`);
- `absorb`, `noise_key`, `uniform`, `normal`: the counter-based random numbers of the
  noise (SplitMix64's mixing function over (seed, generation, room, trial, step,
  channel), and a Box-Muller transform with a written-out logarithm).

The functions compile with numba (the kernel calls them) and run as plain Python.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from islandgp.common.jit import jit
from islandgp.common.world.geometry import DIRECTIONS

RAD = 0.017453292519943295  # the float64 nearest pi / 180
SQRT_HALF = 0.7071067811865476  # the float64 nearest sqrt(1/2)
LN2 = 0.6931471805599453  # the float64 nearest ln 2
TWO_M53 = 1.0 / 9007199254740992.0  # 2**-53


def _factorial(n: int) -> float:
    return float(math.factorial(n))  # exact in float64 for n <= 22


# sin x = x + x * (x2 * P(x2)), P = S1 + x2 (S2 + ... + x2 S8), S_k = (-1)^k / (2k+1)!
S1, S2, S3, S4, S5, S6, S7, S8 = ((-1.0) ** k / _factorial(2 * k + 1) for k in range(1, 9))
# cos x = 1 + x2 * Q(x2), Q = C1 + x2 (C2 + ... + x2 C8), C_k = (-1)^k / (2k)!
C1, C2, C3, C4, C5, C6, C7, C8 = ((-1.0) ** k / _factorial(2 * k) for k in range(1, 9))
# ln m = 2 s (1 + s2 (L1 + s2 (L2 + ... + s2 L11))), L_k = 1 / (2k+1)
L1, L2, L3, L4, L5, L6, L7, L8, L9, L10, L11 = (1.0 / (2 * k + 1) for k in range(1, 12))

# noise channels: sensor k draws its normal from channels 2k and 2k + 1
CH_TURN = 64
CH_STEP = 66
CH_SLIP = 68
MAX_SENSORS = 32


@jit
def norm_angle(a):
    """a (degrees) in [0, 360): fmod, then one correction each way; -0.0 becomes 0.0."""
    a = np.fmod(a, 360.0)
    if a < 0.0:
        a = a + 360.0
    if a >= 360.0:
        a = 0.0
    return a + 0.0


@jit
def _sin(x):
    x2 = x * x
    p = S8
    p = p * x2 + S7
    p = p * x2 + S6
    p = p * x2 + S5
    p = p * x2 + S4
    p = p * x2 + S3
    p = p * x2 + S2
    p = p * x2 + S1
    return x + x * (x2 * p)


@jit
def _cos(x):
    x2 = x * x
    p = C8
    p = p * x2 + C7
    p = p * x2 + C6
    p = p * x2 + C5
    p = p * x2 + C4
    p = p * x2 + C3
    p = p * x2 + C2
    p = p * x2 + C1
    return 1.0 + x2 * p


@jit
def direction(phi):
    """(dx, dy, k) of the absolute angle phi in [0, 360): the spec's table entry k when
    phi is a multiple of 30 degrees, else the polynomial cosine and sine and k = -1."""
    if np.fmod(phi, 30.0) == 0.0:
        k = int(phi / 30.0)
        return DIRECTIONS[k, 0], DIRECTIONS[k, 1], k
    r = np.fmod(phi, 90.0)  # exact; phi - r is an exact multiple of 90
    q = int((phi - r) / 90.0)
    if r <= 45.0:
        x = r * RAD
        c = _cos(x)
        s = _sin(x)
    else:
        x = (90.0 - r) * RAD  # exact (Sterbenz)
        c = _sin(x)
        s = _cos(x)
    if q == 0:
        return c, s, -1
    if q == 1:
        return -s, c, -1
    if q == 2:
        return -c, -s, -1
    return s, -c, -1


@jit
def ln(u):
    """The natural logarithm of u in (0, 1), written out (frexp is exact)."""
    m, e = math.frexp(u)  # u = m * 2**e, 0.5 <= m < 1
    if m < SQRT_HALF:
        m = m * 2.0
        e = e - 1
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    p = L11
    p = p * s2 + L10
    p = p * s2 + L9
    p = p * s2 + L8
    p = p * s2 + L7
    p = p * s2 + L6
    p = p * s2 + L5
    p = p * s2 + L4
    p = p * s2 + L3
    p = p * s2 + L2
    p = p * s2 + L1
    p = p * s2 + 1.0
    return float(e) * LN2 + (2.0 * s) * p


# --- counter-based random numbers -----------------------------------------------------------
# SplitMix64's constants. The compiled versions work in uint64 (wrapping); without the JIT
# the same functions run on Python ints masked to 64 bits (numpy scalars would warn).

MASK = (1 << 64) - 1
GAMMA_INT = 0x9E3779B97F4A7C15
M1_INT = 0xBF58476D1CE4E5B9
M2_INT = 0x94D049BB133111EB
GAMMA = np.uint64(GAMMA_INT)
M1 = np.uint64(M1_INT)
M2 = np.uint64(M2_INT)
ONE = np.uint64(1)
SH11 = np.uint64(11)
SH27 = np.uint64(27)
SH30 = np.uint64(30)
SH31 = np.uint64(31)


def _absorb_py(z, v):
    z = (int(z) + (int(v) + 1) * GAMMA_INT) & MASK
    z = ((z ^ (z >> 30)) * M1_INT) & MASK
    z = ((z ^ (z >> 27)) * M2_INT) & MASK
    return z ^ (z >> 31)


def _uniform_py(w):
    return float((int(w) >> 11) | 1) * TWO_M53


@jit
def _absorb_nb(z, v):
    z = np.uint64(z) + (np.uint64(v) + ONE) * GAMMA
    z = (z ^ (z >> SH30)) * M1
    z = (z ^ (z >> SH27)) * M2
    return z ^ (z >> SH31)


@jit
def _uniform_nb(w):
    return float((np.uint64(w) >> SH11) | ONE) * TWO_M53


if numba.config.DISABLE_JIT:  # type: ignore[attr-defined]
    absorb = _absorb_py
    uniform = _uniform_py
    KEY_ZERO: object = 0
else:
    absorb = _absorb_nb
    uniform = _uniform_nb
    KEY_ZERO = np.uint64(0)


@jit
def noise_key(seed, generation, room, trial):
    """The key of one (program, room, trial) run: every program of a generation gets the
    same key for the same room and trial."""
    return absorb(absorb(absorb(absorb(KEY_ZERO, seed), generation), room), trial)


@jit
def draw(key, step, channel):
    """The uniform number in (0, 1) of a run's `step` and `channel`."""
    return uniform(absorb(absorb(key, step), channel))


@jit
def normal(key, step, channel):
    """A standard normal number from channels `channel` and `channel + 1` (Box-Muller,
    the cosine branch, with the written-out ln and cosine)."""
    u1 = draw(key, step, channel)
    u2 = draw(key, step, channel + 1)
    c, _, _ = direction(norm_angle(360.0 * u2))
    return math.sqrt(-2.0 * ln(u1)) * c


def key_int(seed: int, generation: int, room: int, trial: int) -> int:
    """`noise_key` as a Python int (for tests and tools)."""
    z = 0
    for v in (seed, generation, room, trial):
        z = _absorb_py(z, v)
    return z
