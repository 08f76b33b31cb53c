/* Adaptive subsampling: the fill pass of one refinement level (OpenCL C 1.2).
 *
 * A subsampled frame traces every s-th pixel of every s-th row first; then, level by level
 * (h = s/2, s/4, ..., 1), each pixel at a multiple of h not yet done is either filled with
 * the mean of its two or four neighbours at distance h (done at the level before) or listed
 * to be traced (the render kernel with from_list set). A pixel is filled only where those
 * neighbours agree: every RGBA component within `tol`, their depths all infinite or all
 * finite within `depth_tol` relative, and, with inputs, the inputs at the pixel and its
 * neighbours within the same bounds (a triangle's edge is traced, not blurred). Pixels at the
 * image border without a neighbour, and the --pixel ray, are always traced.
 *
 * A listed pixel's alpha is set to NaN until its ray writes it (no ray writes NaN): where
 * the levels are all filled before one pass traces every listed pixel, a pixel next to one
 * still to be traced is listed too, and every pixel filled then has the value it would have
 * had with a pass after each level.
 */

/* an occluder's distance as the render kernel reads it: NaN, +inf and <= 0 mean none */
inline float gv_fill_limit(__global const float *limit, uint p)
{
    float l = limit[p];
    return (isnan(l) || l <= 0.0f) ? INFINITY : l;
}

/* lo..hi of depths (or limits) agree: all infinite, or all finite within rel of the nearest */
inline bool gv_fill_depths_agree(float lo, float hi, float rel)
{
    if (isinf(lo))
        return true; /* lo infinite: so is hi */
    return !isinf(hi) && hi - lo <= rel * lo;
}

/* Whether pixel (x, y) of level h is filled (its value written) or must be traced. */
inline bool gv_fill_pixel(__global float4 *rgba, __global float *depth, __global const float *limit,
                          __global const float4 *color_in, uint has_limit, uint has_color_in, uint width,
                          uint height, uint x, uint y, uint h, uint odd_x, uint odd_y, float tol, float depth_tol,
                          uint debug_pixel)
{
    /* neighbours at distance h: left/right, above/below, or the four diagonals */
    int dx[4], dy[4];
    uint n;
    if (odd_x && !odd_y) {
        dx[0] = -1, dy[0] = 0, dx[1] = 1, dy[1] = 0;
        n = 2u;
    } else if (!odd_x && odd_y) {
        dx[0] = 0, dy[0] = -1, dx[1] = 0, dy[1] = 1;
        n = 2u;
    } else {
        dx[0] = -1, dy[0] = -1, dx[1] = 1, dy[1] = -1, dx[2] = -1, dy[2] = 1, dx[3] = 1, dy[3] = 1;
        n = 4u;
    }
    uint p = y * width + x;
    if (p == debug_pixel || (odd_x && x + h >= width) || (odd_y && y + h >= height))
        return false;
    float4 lo = (float4)(INFINITY), hi = (float4)(-INFINITY), sum = (float4)(0.0f);
    float dlo = INFINITY, dhi = -INFINITY, dsum = 0.0f;
    float4 clo = has_color_in ? color_in[p] : (float4)(0.0f), chi = clo;
    float llo = has_limit ? gv_fill_limit(limit, p) : INFINITY, lhi = llo;
    for (uint k = 0u; k < n; ++k) {
        uint q = (uint)((int)y + dy[k] * (int)h) * width + (uint)((int)x + dx[k] * (int)h);
        float4 c = rgba[q];
        if (isnan(c.w))
            return false; /* a neighbour still to be traced */
        float d = depth[q];
        lo = fmin(lo, c);
        hi = fmax(hi, c);
        sum += c;
        dlo = fmin(dlo, d);
        dhi = fmax(dhi, d);
        dsum += d;
        if (has_color_in) {
            float4 ci = color_in[q];
            clo = fmin(clo, ci);
            chi = fmax(chi, ci);
        }
        if (has_limit) {
            float l = gv_fill_limit(limit, q);
            llo = fmin(llo, l);
            lhi = fmax(lhi, l);
        }
    }
    float4 spread = fmax(hi - lo, chi - clo);
    if (fmax(fmax(spread.x, spread.y), fmax(spread.z, spread.w)) > tol)
        return false;
    if (!gv_fill_depths_agree(dlo, dhi, depth_tol) || !gv_fill_depths_agree(llo, lhi, depth_tol))
        return false;
    float inv = 1.0f / (float)n;
    rgba[p] = sum * inv;
    depth[p] = isinf(dlo) ? INFINITY : dsum * inv;
    return true;
}

__kernel void fill_level(__global float4 *rgba, __global float *depth, __global const float *limit,
                         __global const float4 *color_in, uint has_limit, uint has_color_in, uint width,
                         uint height, uint h, float tol, float depth_tol, uint debug_pixel, __global uint *list)
{
    uint gx = get_global_id(0), gy = get_global_id(1);
    uint x = gx * h, y = gy * h;
    uint odd_x = gx & 1u, odd_y = gy & 1u;
    /* outside, or done at a coarser level: nothing to do */
    bool todo = x < width && y < height && (odd_x || odd_y);
    bool trace = todo && !gv_fill_pixel(rgba, depth, limit, color_in, has_limit, has_color_in, width, height, x, y,
                                        h, odd_x, odd_y, tol, depth_tol, debug_pixel);
    if (trace)
        rgba[y * width + x].w = NAN; /* to be traced: the finer levels' fills see it pending */
#ifdef GV_LOCAL_COUNTERS
    /* GPUs: one global atomic per work group (a frame lists up to a million pixels); on CPUs
     * the barriers cost more than the atomics they save */
    __local uint l_count, l_base;
    uint lid = get_local_id(1) * get_local_size(0) + get_local_id(0);
    if (lid == 0u)
        l_count = 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    uint mine = trace ? atomic_inc(&l_count) : 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0u)
        l_base = l_count ? atomic_add(&list[0], l_count) : 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (trace)
        list[1u + l_base + mine] = y * width + x;
#else
    if (trace)
        list[1u + atomic_inc(&list[0])] = y * width + x;
#endif
}
