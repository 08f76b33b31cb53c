/* Stream compaction of the per-node request counts into a list of node ids and their counts
 * (OpenCL C 1.2).
 *
 * OpenCL 1.2 has no work-group scan built-ins, so this is the classic three passes over
 * chunks of GV_WG * GV_ITEMS flags: count per work group, one work group scans the counts,
 * then each work group writes its ids (and their counts) in index order (a local Hillis-Steele scan per
 * sweep), so the output is deterministic. Counts are cleared as they are read.
 */

#ifndef GV_WG
#define GV_WG 256
#endif
#ifndef GV_ITEMS
#define GV_ITEMS 16
#endif

/* Inclusive Hillis-Steele scan of GV_WG values in local memory; every work item calls it
 * after a barrier that follows its write of a[lid]. */
inline void gv_local_inclusive_scan(__local uint *a, uint lid)
{
    for (uint off = 1; off < GV_WG; off <<= 1) {
        uint v = lid >= off ? a[lid - off] : 0u;
        barrier(CLK_LOCAL_MEM_FENCE);
        a[lid] += v;
        barrier(CLK_LOCAL_MEM_FENCE);
    }
}

__kernel __attribute__((reqd_work_group_size(GV_WG, 1, 1))) void compact_count(__global const uint *flags, uint n,
                                                                                __global uint *group_counts)
{
    __local uint total;
    uint lid = get_local_id(0);
    uint base = get_group_id(0) * (GV_WG * GV_ITEMS);
    if (lid == 0)
        total = 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    uint mine = 0u;
    for (uint k = 0; k < GV_ITEMS; ++k) {
        uint i = base + k * GV_WG + lid;
        mine += (i < n && flags[i]) ? 1u : 0u;
    }
    if (mine)
        atomic_add(&total, mine);
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0)
        group_counts[get_group_id(0)] = total;
}

/* Exclusive scan of the group counts in place, by one work group; the sum goes to *total. */
__kernel __attribute__((reqd_work_group_size(GV_WG, 1, 1))) void compact_scan(__global uint *group_counts,
                                                                               uint n_groups, __global uint *total)
{
    __local uint part[GV_WG];
    uint lid = get_local_id(0);
    uint per = (n_groups + GV_WG - 1) / GV_WG;
    uint lo = min(lid * per, n_groups), hi = min(lo + per, n_groups);
    uint sum = 0u;
    for (uint i = lo; i < hi; ++i)
        sum += group_counts[i];
    part[lid] = sum;
    barrier(CLK_LOCAL_MEM_FENCE);
    gv_local_inclusive_scan(part, lid);
    uint run = part[lid] - sum; /* exclusive prefix of this work item's range */
    for (uint i = lo; i < hi; ++i) {
        uint c = group_counts[i];
        group_counts[i] = run;
        run += c;
    }
    if (lid == GV_WG - 1)
        *total = part[GV_WG - 1];
}

/* Writes the ids of each work group's set flags from its offset on; a group whose chunk has
 * none (its offset equals the next one) leaves at once, every work item alike. */
__kernel __attribute__((reqd_work_group_size(GV_WG, 1, 1))) void compact_write(__global uint *flags, uint n,
                                                                                uint n_groups,
                                                                                __global const uint *group_offsets,
                                                                                __global const uint *total,
                                                                                __global uint *out,
                                                                                __global uint *out_counts)
{
    __local uint scan[GV_WG];
    uint lid = get_local_id(0);
    uint group = get_group_id(0);
    uint base = group * (GV_WG * GV_ITEMS);
    uint run = group_offsets[group];
    uint next = group + 1u < n_groups ? group_offsets[group + 1u] : *total;
    if (next == run)
        return;
    for (uint k = 0; k < GV_ITEMS; ++k) {
        uint i = base + k * GV_WG + lid;
        uint count = i < n ? flags[i] : 0u;
        uint f = count ? 1u : 0u;
        scan[lid] = f;
        barrier(CLK_LOCAL_MEM_FENCE);
        gv_local_inclusive_scan(scan, lid);
        if (f) {
            out[run + scan[lid] - 1u] = i;
            out_counts[run + scan[lid] - 1u] = count;
            flags[i] = 0u;
        }
        uint sweep = scan[GV_WG - 1];
        barrier(CLK_LOCAL_MEM_FENCE);
        run += sweep;
    }
}
