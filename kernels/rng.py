"""Counter-based random numbers: a pure function of (seed, swimmer, step, sample, h, component).

No state is carried between threads or launches, so a seed gives the same numbers whatever
the thread count, the batch size or the backend.
"""

import taichi as ti


@ti.func
def mix32(x: ti.u32) -> ti.u32:
    """lowbias32 integer finaliser (good avalanche, 2 multiplies)."""
    x ^= x >> ti.u32(16)
    x *= ti.u32(0x7FEB352D)
    x ^= x >> ti.u32(15)
    x *= ti.u32(0x846CA68B)
    x ^= x >> ti.u32(16)
    return x


@ti.func
def key(seed: ti.u32, swimmer: ti.i32, step: ti.i32, sample: ti.i32) -> ti.u32:
    """A 32-bit stream key for one (seed, swimmer, control step, MPPI sample)."""
    k = mix32(seed ^ ti.u32(0x9E3779B9))
    k = mix32(k ^ ti.cast(swimmer, ti.u32))
    k = mix32(k ^ ti.cast(step, ti.u32))
    k = mix32(k ^ ti.cast(sample, ti.u32))
    return k


@ti.func
def uniform(k: ti.u32, counter: ti.i32) -> ti.f32:
    """Uniform in (0, 1) from stream key k and a counter (24 random bits, never 0 or 1)."""
    bits = mix32(k ^ mix32(ti.cast(counter, ti.u32) + ti.u32(0x632BE5AB)))
    return (ti.cast(bits >> ti.u32(8), ti.f32) + 0.5) * (1.0 / 16777216.0)


@ti.func
def normal2(k: ti.u32, counter: ti.i32) -> ti.math.vec2:
    """Two independent standard normals (Box-Muller) from counters 2c and 2c+1."""
    u1 = uniform(k, 2 * counter)
    u2 = uniform(k, 2 * counter + 1)
    r = ti.sqrt(-2.0 * ti.log(u1))
    a = 6.283185307179586 * u2
    return ti.math.vec2(r * ti.cos(a), r * ti.sin(a))


@ti.func
def normal_fast(k: ti.u32, counter: ti.i32) -> ti.f32:
    """Approximately standard normal from one hash: the sum of its four bytes (Irwin-Hall,
    n = 4), standardised. Bounded at +-3.46; three times cheaper than Box-Muller, which
    matters because MPPI draws one per rollout step and component."""
    bits = mix32(k ^ mix32(ti.cast(counter, ti.u32) + ti.u32(0x632BE5AB)))
    s = ((bits & ti.u32(0xFF)) + ((bits >> ti.u32(8)) & ti.u32(0xFF))
         + ((bits >> ti.u32(16)) & ti.u32(0xFF)) + (bits >> ti.u32(24)))
    # mean 4 * 127.5, std sqrt(4 * (256^2 - 1) / 12)
    return (ti.cast(s, ti.f32) - 510.0) * (1.0 / 147.80165)
