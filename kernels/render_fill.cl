/* Adaptive subsampling: the fill passes of a subsampled frame (OpenCL C 1.2).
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
 * A listed pixel's alpha is set to NaN until its ray writes it (no ray writes NaN), its depth
 * to infinity. Where the levels are all filled before one pass traces every listed pixel, a
 * pixel next to one still to be traced is listed too, and every pixel filled then has the value it would have
 * had with a pass after each level. Such a frame fills all its levels in one launch
 * (fill_levels); a frame with a pass per level launches fill_level for each.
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

/* The neighbours at distance h of a pixel of a level (as offsets in units of h): left/right,
 * above/below, or the four diagonals; returns how many. */
inline uint gv_fill_neighbours(uint odd_x, uint odd_y, int *dx, int *dy)
{
    if (odd_x && !odd_y) {
        dx[0] = -1, dy[0] = 0, dx[1] = 1, dy[1] = 0;
        return 2u;
    }
    if (!odd_x && odd_y) {
        dx[0] = 0, dy[0] = -1, dx[1] = 0, dy[1] = 1;
        return 2u;
    }
    dx[0] = -1, dy[0] = -1, dx[1] = 1, dy[1] = -1, dx[2] = -1, dy[2] = 1, dx[3] = 1, dy[3] = 1;
    return 4u;
}

/* The image index of the neighbour at offset (dx, dy) * h of pixel (x, y) */
inline uint gv_fill_neighbour_pixel(uint x, uint y, uint h, int dx, int dy, uint width)
{
    return (uint)((int)y + dy * (int)h) * width + (uint)((int)x + dx * (int)h);
}

/* A pixel traced whatever its neighbours: the --pixel ray, and one at the image's border
 * without a neighbour on the far side */
inline bool gv_fill_always_traced(uint p, uint x, uint y, uint h, uint odd_x, uint odd_y, uint width, uint height,
                                  uint debug_pixel)
{
    return p == debug_pixel || (odd_x && x + h >= width) || (odd_y && y + h >= height);
}

/* Whether pixel p is filled from its n neighbours (pixels q, values c and d, none pending):
 * if so, their mean goes to *fill and *fill_depth. */
inline bool gv_fill_agree(const float4 *c, const float *d, const uint *q, uint n, uint p,
                          __global const float *limit, __global const float4 *color_in, uint has_limit,
                          uint has_color_in, float tol, float depth_tol, float4 *fill, float *fill_depth)
{
    float4 lo = (float4)(INFINITY), hi = (float4)(-INFINITY), sum = (float4)(0.0f);
    float dlo = INFINITY, dhi = -INFINITY, dsum = 0.0f;
    float4 clo = has_color_in ? color_in[p] : (float4)(0.0f), chi = clo;
    float llo = has_limit ? gv_fill_limit(limit, p) : INFINITY, lhi = llo;
    for (uint k = 0u; k < n; ++k) {
        lo = fmin(lo, c[k]);
        hi = fmax(hi, c[k]);
        sum += c[k];
        dlo = fmin(dlo, d[k]);
        dhi = fmax(dhi, d[k]);
        dsum += d[k];
        if (has_color_in) {
            float4 ci = color_in[q[k]];
            clo = fmin(clo, ci);
            chi = fmax(chi, ci);
        }
        if (has_limit) {
            float l = gv_fill_limit(limit, q[k]);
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
    *fill = sum * inv;
    *fill_depth = isinf(dlo) ? INFINITY : dsum * inv;
    return true;
}

/* Whether pixel (x, y) of level h is filled (its value written) or must be traced. */
inline bool gv_fill_pixel(__global float4 *rgba, __global float *depth, __global const float *limit,
                          __global const float4 *color_in, uint has_limit, uint has_color_in, uint width,
                          uint height, uint x, uint y, uint h, uint odd_x, uint odd_y, float tol, float depth_tol,
                          uint debug_pixel)
{
    uint p = y * width + x;
    if (gv_fill_always_traced(p, x, y, h, odd_x, odd_y, width, height, debug_pixel))
        return false;
    int dx[4], dy[4];
    uint n = gv_fill_neighbours(odd_x, odd_y, dx, dy), q[4];
    float4 c[4];
    float d[4];
    for (uint k = 0u; k < n; ++k) {
        q[k] = gv_fill_neighbour_pixel(x, y, h, dx[k], dy[k], width);
        c[k] = rgba[q[k]];
        if (isnan(c[k].w))
            return false; /* a neighbour still to be traced */
        d[k] = depth[q[k]];
    }
    float4 fill;
    float fill_depth;
    if (!gv_fill_agree(c, d, q, n, p, limit, color_in, has_limit, has_color_in, tol, depth_tol, &fill, &fill_depth))
        return false;
    rgba[p] = fill;
    depth[p] = fill_depth;
    return true;
}

/* Reserves room in the list for the work group's pixels to trace, `n` of them this work
 * item's, with one global atomic (a frame lists up to a million pixels): returns where this
 * item's first goes (after the count). Every work item of the group calls it. */
inline uint gv_fill_list_reserve(uint n, __local uint *count, __local uint *base, __global uint *list)
{
    uint lid = get_local_id(1) * get_local_size(0) + get_local_id(0);
    if (lid == 0u)
        *count = 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    uint mine = n ? atomic_add(count, n) : 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0u)
        *base = *count ? atomic_add(&list[0], *count) : 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    return 1u + *base + mine;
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
    if (trace) { /* to be traced: the finer levels' fills see it pending (its ray writes both) */
        rgba[y * width + x].w = NAN;
        depth[y * width + x] = INFINITY;
    }
#ifdef GV_LOCAL_COUNTERS
    /* GPUs: one global atomic per work group; on CPUs the barriers cost more than the atomics
     * they save */
    __local uint l_count, l_base;
    uint at = gv_fill_list_reserve(trace ? 1u : 0u, &l_count, &l_base, list);
    if (trace)
        list[at] = y * width + x;
#else
    if (trace)
        list[1u + atomic_inc(&list[0])] = y * width + x;
#endif
}

/* Every level of a frame of stride `stride` filled in one launch, for a frame that traces all
 * its listed pixels in one pass: a work group takes a tile of GV_FILL_TILE^2 pixels (a
 * multiple of every stride) and fills it level by level in local memory, so the image is read
 * once (its first rays) and written once, where a launch per level reads and writes it at
 * each level. A tile's pixels need only neighbours in the tile and on the first row and
 * column past it, which lie on the first pass's rows or columns: the group fills those too
 * (at every level but the last), with the same values their own group gives them. Pixels,
 * values and list are those of the launches per level (fill_level), bit for bit.
 * A group has GV_FILL_ITEMS^2 work items; a tile larger than the group gives each item more
 * cells between the same barriers and list reservation (the fills are bound by their
 * instructions: bench/RESULTS.md). */
#ifndef GV_FILL_TILE
#define GV_FILL_TILE 16
#endif
#define GV_FILL_ITEMS 16
#define GV_FILL_SIDE (GV_FILL_TILE + 1)
#if GV_FILL_TILE % GV_FILL_ITEMS
#error "GV_FILL_TILE must be a multiple of GV_FILL_ITEMS"
#endif

/* Fills (or marks to be traced) the tile's cell (lx, ly) of level h = 1 << log_h (odd in
 * units of h along one axis or both), if it lies in the image; its neighbours, of coarser
 * levels, are in local memory. */
inline void gv_fill_cell(__local float4 *l_rgba, __local float *l_depth, uint lx, uint ly, uint log_h, uint x0,
                         uint y0, __global const float *limit, __global const float4 *color_in, uint has_limit,
                         uint has_color_in, uint width, uint height, float tol, float depth_tol, uint debug_pixel)
{
    uint h = 1u << log_h, x = x0 + lx, y = y0 + ly;
    /* x0 and y0 are multiples of 2h: the parities are the image's */
    uint odd_x = (lx >> log_h) & 1u, odd_y = (ly >> log_h) & 1u;
    if (x >= width || y >= height)
        return;
    uint p = y * width + x, i = ly * GV_FILL_SIDE + lx;
    bool filled = false;
    float4 fill;
    float fill_depth;
    if (!gv_fill_always_traced(p, x, y, h, odd_x, odd_y, width, height, debug_pixel)) {
        int dx[4], dy[4];
        uint n = gv_fill_neighbours(odd_x, odd_y, dx, dy), q[4];
        float4 c[4];
        float d[4];
        bool pending = false;
        for (uint k = 0u; k < n; ++k) {
            uint j = (uint)((int)i + (dy[k] * GV_FILL_SIDE + dx[k]) * (int)h);
            q[k] = gv_fill_neighbour_pixel(x, y, h, dx[k], dy[k], width);
            c[k] = l_rgba[j];
            d[k] = l_depth[j];
            pending |= isnan(c[k].w); /* a neighbour still to be traced */
        }
        filled = !pending && gv_fill_agree(c, d, q, n, p, limit, color_in, has_limit, has_color_in, tol, depth_tol,
                                           &fill, &fill_depth);
    }
    l_rgba[i] = filled ? fill : (float4)(NAN);
    l_depth[i] = filled ? fill_depth : INFINITY;
}

/* Whether pixel (x, y) is inside the image and one of the levels' (not a first ray) */
inline bool gv_fill_todo(uint x, uint y, uint width, uint height, uint stride_mask)
{
    return x < width && y < height && ((x | y) & stride_mask) != 0u;
}

/* Work groups of GV_FILL_ITEMS x GV_FILL_ITEMS items; `log_stride`: log2 of the stride, at
 * least 1. */
__kernel void fill_levels(__global float4 *rgba, __global float *depth, __global const float *limit,
                          __global const float4 *color_in, uint has_limit, uint has_color_in, uint width,
                          uint height, uint log_stride, float tol, float depth_tol, uint debug_pixel,
                          __global uint *list)
{
    __local float4 l_rgba[GV_FILL_SIDE * GV_FILL_SIDE];
    __local float l_depth[GV_FILL_SIDE * GV_FILL_SIDE];
    __local uint l_count, l_base;
    uint a = get_local_id(0), b = get_local_id(1);
    uint x0 = get_group_id(0) * GV_FILL_TILE, y0 = get_group_id(1) * GV_FILL_TILE;
    /* the first pass's rays: the cells (i, j) << log_stride, up to the side's last */
    for (uint j = b << log_stride; j <= GV_FILL_TILE; j += GV_FILL_ITEMS << log_stride)
        for (uint i = a << log_stride; i <= GV_FILL_TILE; i += GV_FILL_ITEMS << log_stride)
            if (x0 + i < width && y0 + j < height) {
                uint p = (y0 + j) * width + x0 + i;
                l_rgba[j * GV_FILL_SIDE + i] = rgba[p];
                l_depth[j * GV_FILL_SIDE + i] = depth[p];
            }
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint log_h = log_stride; log_h-- > 0u;) {
        /* the level's cells, up to the row and column past the tile at h >= 2 (at h = 1 no cell
         * of the tile reads those), a kind at a time: odd column, odd row, or both (in units of
         * h). A warp's items then take the same neighbours, where cells taken in rows would mix
         * the three kinds in each warp and run the branches of all of them. */
        uint last = log_h ? GV_FILL_TILE : GV_FILL_TILE - 1u, step = GV_FILL_ITEMS << (log_h + 1u);
        for (uint kind = 1u; kind <= 3u; ++kind) {
            uint ox = (kind & 1u) << log_h, oy = (kind >> 1) << log_h;
            for (uint j = (b << (log_h + 1u)) + oy; j <= last; j += step)
                for (uint i = (a << (log_h + 1u)) + ox; i <= last; i += step)
                    gv_fill_cell(l_rgba, l_depth, i, j, log_h, x0, y0, limit, color_in, has_limit, has_color_in,
                                 width, height, tol, depth_tol, debug_pixel);
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    /* the whole tile written back, its first rays unchanged and its pixels to trace with an
     * infinite depth (their rays write both), as fill_level leaves them */
    uint stride_mask = (1u << log_stride) - 1u, traced = 0u;
    for (uint j = b; j < GV_FILL_TILE; j += GV_FILL_ITEMS)
        for (uint i = a; i < GV_FILL_TILE; i += GV_FILL_ITEMS) {
            uint x = x0 + i, y = y0 + j, c = j * GV_FILL_SIDE + i;
            if (x < width && y < height) {
                rgba[y * width + x] = l_rgba[c];
                depth[y * width + x] = l_depth[c];
                traced += gv_fill_todo(x, y, width, height, stride_mask) && isnan(l_rgba[c].w);
            }
        }
    uint at = gv_fill_list_reserve(traced, &l_count, &l_base, list);
    for (uint j = b; traced && j < GV_FILL_TILE; j += GV_FILL_ITEMS)
        for (uint i = a; i < GV_FILL_TILE; i += GV_FILL_ITEMS) {
            uint x = x0 + i, y = y0 + j;
            if (gv_fill_todo(x, y, width, height, stride_mask) && isnan(l_rgba[j * GV_FILL_SIDE + i].w))
                list[at++] = y * width + x;
        }
}
