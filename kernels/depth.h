/* Depth conventions on the device (float32). Host twin and derivations: runtime/depth.py.
 * Everything goes through linear eye depth d (> 0 in front of the camera); +INFINITY means
 * "no occluder", as does a linear depth <= 0 (a linear buffer cleared to 0). The GL form
 * d = f·n / (n + (1 − Z)(f − n)) has no cancellation: 1 − Z is exact for Z ≥ ½ and every
 * term is positive, so the error is a few ulps of d at any zn/zf ratio (tests/test_depth.py
 * bounds it). */
#ifndef GV_DEPTH_H
#define GV_DEPTH_H

#define GV_DEPTH_GL 0
#define GV_DEPTH_REVERSED 1
#define GV_DEPTH_EYE 2
#define GV_DEPTH_RAY 3
#define GV_DEPTH_EXR 4

/* value in `convention` → eye depth; ray_factor = ‖v_e‖/|v_e3| of the pixel's ray, and for
 * GV_DEPTH_RAY `value` must already be a world distance (t·‖dir‖). zf may be INFINITY for
 * reversed-Z. */
inline float gv_eye_depth(float value, int convention, float zn, float zf, float ray_factor)
{
    if (isnan(value) || isinf(value))
        return INFINITY;
    switch (convention) {
    case GV_DEPTH_GL:
        if (value >= 1.0f)
            return INFINITY;
        return zf * zn / (zn + (1.0f - value) * (zf - zn));
    case GV_DEPTH_REVERSED:
        if (value <= 0.0f)
            return INFINITY;
        return isinf(zf) ? zn / value : zf * zn / (zn + value * (zf - zn));
    case GV_DEPTH_RAY:
        return value <= 0.0f ? INFINITY : value / ray_factor;
    default: /* eye, exr */
        return value <= 0.0f ? INFINITY : value;
    }
}

/* eye depth → value in `convention` (the inverse of gv_eye_depth). */
inline float gv_depth_from_eye(float d, int convention, float zn, float zf, float ray_factor)
{
    switch (convention) {
    case GV_DEPTH_GL:
        if (!(d < zf))
            return 1.0f;
        return clamp(1.0f - zn * (zf - d) / (d * (zf - zn)), 0.0f, 1.0f);
    case GV_DEPTH_REVERSED:
        if (!(d < zf))
            return 0.0f;
        return clamp(isinf(zf) ? zn / d : zn * (zf - d) / (d * (zf - zn)), 0.0f, 1.0f);
    case GV_DEPTH_RAY:
        return isinf(d) ? INFINITY : d * ray_factor;
    default:
        return isinf(d) ? INFINITY : d;
    }
}

#endif
