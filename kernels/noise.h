/* Gradient noise and its fractal sum with interval early termination (seed section 4).
 *
 * Positions are fixed point, not float: one ulong per axis holds x mod 256 in Q8.56 (8
 * integer bits, 56 fraction bits). The lattice has period 256, so 2^i * x mod 256 is just
 * a left shift by i, exact for every octave; float32 positions would lose the fraction of
 * 2^i * x once it passes 2^23 and the high octaves would band. The host reference
 * (gv.tools.noise) does the same integer arithmetic, so both sides see the same lattice
 * cell and the same 24-bit fraction at every octave.
 *
 * Octave i evaluates noise(2^i * x + o_i) with a per-octave offset o_i drawn from the seed:
 * without it every octave vanishes on the dyadic points of a regular grid (gradient noise
 * is 0 on its lattice), and |noise| <= a still holds since o_i only shifts the domain.
 */
#ifndef GV_NOISE_H
#define GV_NOISE_H

#define GV_NOISE_MAX_OCTAVES 32

/* Address space of the gv_noise struct (and so of the permutation). __constant suits
 * caches that broadcast; the permutation is read at data-dependent indices, which some
 * GPUs serialise in constant memory, so the host may build with -DGV_NOISE_AS=__global. */
#ifndef GV_NOISE_AS
#define GV_NOISE_AS __constant
#endif

/* Check switches (flags argument). */
#define GV_NOISE_CHECK_OUTSIDE 1 /* check 1: stop when [f_n - D, f_n + D] misses every interval */
#define GV_NOISE_CHECK_INSIDE 2  /* check 2: inside one interval -> finish with no more checks */

/* Classification of one evaluation. */
#define GV_NOISE_FULL 0    /* every octave summed, no decision taken on the way */
#define GV_NOISE_BELOW 1   /* stopped by check 1: the whole range is below every interval */
#define GV_NOISE_ABOVE 2   /* stopped by check 1: the whole range is above every interval */
#define GV_NOISE_BETWEEN 3 /* stopped by check 1: the range falls in a gap between intervals */
#define GV_NOISE_INSIDE 4  /* check 2 fired: the full sum lies inside one interval */

/* One noise definition; gv.tools.noise.NOISE_STRUCT is its NumPy twin (checked on device). */
typedef struct {
    ulong offset[3 * GV_NOISE_MAX_OCTAVES]; /* o_i as Q8.56, xyz per octave */
    float4 lo;                              /* default intervals: lower bounds ...     */
    float4 hi;                              /* ... and upper bounds (empty slot: lo > hi) */
    float amp[GV_NOISE_MAX_OCTAVES];        /* weight of octave i: p^i (x fade, host-side) */
    uchar perm[256];                        /* the seeded permutation */
    /* tail[n] >= a * sum_{i>=n} |amp[i]| plus a float32 rounding margin: the D of the seed,
     * precomputed on the host in float64 and rounded up so the device never under-bounds. */
    float tail[GV_NOISE_MAX_OCTAVES + 1];
    int octaves; /* N */
    int flags;   /* default check switches */
} gv_noise;

inline float gv_noise_fade(float t)
{
    return t * t * t * (t * (t * 6.0f - 15.0f) + 10.0f);
}

/* Perlin's improved-noise gradients: the 12 cube edge midpoints, 4 of them repeated. */
inline float gv_noise_grad(uint h, float x, float y, float z)
{
    h &= 15u;
    float u = h < 8u ? x : y;
    float v = h < 4u ? y : ((h == 12u || h == 14u) ? x : z);
    return ((h & 1u) ? -u : u) + ((h & 2u) ? -v : v);
}

/* Lattice cell (integer part, 0..255) and fraction (top 24 fraction bits, exact in float). */
inline uint gv_noise_cell(ulong u)
{
    return (uint)(u >> 56);
}

inline float gv_noise_frac(ulong u)
{
    return (float)((uint)(u >> 32) & 0xFFFFFFu) * 0x1p-24f;
}

/* Improved Perlin noise at a Q8.56 position, |result| <= GV_NOISE_BOUND (gv.tools.noise). */
inline float gv_noise_q(GV_NOISE_AS const uchar *P, ulong ux, ulong uy, ulong uz)
{
    uint X = gv_noise_cell(ux), Y = gv_noise_cell(uy), Z = gv_noise_cell(uz);
    float x = gv_noise_frac(ux), y = gv_noise_frac(uy), z = gv_noise_frac(uz);
    float u = gv_noise_fade(x), v = gv_noise_fade(y), w = gv_noise_fade(z);
    uint A = P[X] + Y, B = P[(X + 1u) & 255u] + Y;
    uint AA = P[A & 255u] + Z, AB = P[(A + 1u) & 255u] + Z;
    uint BA = P[B & 255u] + Z, BB = P[(B + 1u) & 255u] + Z;
    float x1 = x - 1.0f, y1 = y - 1.0f, z1 = z - 1.0f; /* exact: 24-bit fractions */
    float n000 = gv_noise_grad(P[AA & 255u], x, y, z);
    float n100 = gv_noise_grad(P[BA & 255u], x1, y, z);
    float n010 = gv_noise_grad(P[AB & 255u], x, y1, z);
    float n110 = gv_noise_grad(P[BB & 255u], x1, y1, z);
    float n001 = gv_noise_grad(P[(AA + 1u) & 255u], x, y, z1);
    float n101 = gv_noise_grad(P[(BA + 1u) & 255u], x1, y, z1);
    float n011 = gv_noise_grad(P[(AB + 1u) & 255u], x, y1, z1);
    float n111 = gv_noise_grad(P[(BB + 1u) & 255u], x1, y1, z1);
    float nx00 = mix(n000, n100, u), nx10 = mix(n010, n110, u);
    float nx01 = mix(n001, n101, u), nx11 = mix(n011, n111, u);
    return mix(mix(nx00, nx10, v), mix(nx01, nx11, v), w);
}

/* noise(2^i * x + o_i): the shift keeps 2^i * x mod 256 exact, wrapping is the period. */
inline float gv_noise_octave(GV_NOISE_AS const gv_noise *nz, ulong x, ulong y, ulong z, int i)
{
    GV_NOISE_AS const ulong *o = nz->offset + 3 * i;
    return gv_noise_q(nz->perm, (x << i) + o[0], (y << i) + o[1], (z << i) + o[2]);
}

/* Fractal sum f_N = sum_{i<N} amp[i] * noise_i(x) with interval early termination.
 *
 * lo/hi: up to four intervals of interest (an unused slot has lo > hi, e.g. +inf/-inf).
 * Per-point intervals are arguments, not struct fields, so a hypertexture kernel can
 * derive them from the local signed distance. Before octave n the remainder is bounded by
 * D = tail[n], so f_N lies in [f_n - D, f_n + D]:
 *   check 1: that range misses every interval -> return f_n, class BELOW/ABOVE/BETWEEN;
 *   check 2: that range lies inside one interval -> sum the rest without checking (INSIDE).
 * Returns f_n (f_N unless check 1 fired); *octaves_done = n, *cls = the classification.
 */
inline float gv_fractal(GV_NOISE_AS const gv_noise *nz, ulong x, ulong y, ulong z, float4 lo,
                        float4 hi, int flags, int *octaves_done, int *cls)
{
    const int N = nz->octaves;
    int checking = flags & (GV_NOISE_CHECK_OUTSIDE | GV_NOISE_CHECK_INSIDE);
    int c = GV_NOISE_FULL;
    float f = 0.0f;
    int n = 0;
    for (; n < N; ++n) {
        if (checking) {
            float d = nz->tail[n];
            float4 bmin = (float4)(f - d), bmax = (float4)(f + d);
            if ((flags & GV_NOISE_CHECK_OUTSIDE) && all(isless(bmax, lo) | isgreater(bmin, hi))) {
                /* Empty slots have lo = +inf / hi = -inf, so they never decide below/above. */
                float lowest = fmin(fmin(lo.x, lo.y), fmin(lo.z, lo.w));
                float highest = fmax(fmax(hi.x, hi.y), fmax(hi.z, hi.w));
                c = bmax.x < lowest ? GV_NOISE_BELOW
                    : (bmin.x > highest ? GV_NOISE_ABOVE : GV_NOISE_BETWEEN);
                break;
            }
            if ((flags & GV_NOISE_CHECK_INSIDE) && any(isgreaterequal(bmin, lo) & islessequal(bmax, hi))) {
                c = GV_NOISE_INSIDE;
                checking = 0;
            }
        }
        f += nz->amp[n] * gv_noise_octave(nz, x, y, z, n);
    }
    *octaves_done = n;
    *cls = c;
    return f;
}

#endif
