// The Mumford-Shah solver's iteration on the device (host/mumford_shah/mumford_shah.h has the model, the
// discretisation and the parameter mapping). One work-item per pixel, TF_MUMFORD_SHAH_GROUP per group:
//
//   ms_dual           psi <- P_K(psi + sigma D vbar), Dykstra warm-started from the increments of
//                     the last iteration (x = x0 - sum of increments), at most maxSweeps sweeps
//   ms_primal         v <- clamp(v - tau D^T psi) with v_0 = 1 and Dirichlet pixels held,
//                     vbar <- 2 v_new - v; on measured iterations also the primal residual's
//                     per-group sum and w = v_new - vbar_old for the dual residual
//   ms_dual_residual  the dual residual's per-group sum, (psi_prev - psi) / sigma - D w
//
// Built after cl/dykstra_project.cl with TF_DYKSTRA_FUNCTIONS_ONLY=1 TF_DYKSTRA_CARRIED=1, whose
// dk_sweep runs the projection on these buffers in place (its DK_* macros name the buffers x,
// parabola, range, shift and the pixel p), in its layout: TF_DYKSTRA_PIXEL_MINOR=1 (GPUs, the
// work-items of a group read neighbouring addresses) or 0 (CPUs, a pixel's state contiguous).
// v, vbar and w use the same choice. Plain OpenCL C 1.2; float only.

#ifndef TF_MUMFORD_SHAH_GROUP
#define TF_MUMFORD_SHAH_GROUP 64
#endif
#ifndef TF_DYKSTRA_PIXEL_MINOR
#define TF_DYKSTRA_PIXEL_MINOR 1
#endif

#if TF_DYKSTRA_PIXEL_MINOR
#define MS_PSI(q, k, c) (((ulong)(k) * 3 + (c)) * pixels + (q))
#define MS_NODE(q, k) ((ulong)(k) * pixels + (q))
#else
#define MS_PSI(q, k, c) (((ulong)(q) * labels + (k)) * 3 + (c))
#define MS_NODE(q, k) ((ulong)(q) * labels + (k))
#endif

/// Sums `value` over the work-group into partials[group] (all work-items must call it).
inline void ms_group_sum(__local float *sums, float value, __global float *partials, const uint store) {
    const uint lid = get_local_id(0);
    sums[lid] = value;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint width = TF_MUMFORD_SHAH_GROUP / 2; width > 0; width /= 2) {
        if (lid < width) sums[lid] += sums[lid + width];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lid == 0 && store) partials[get_group_id(0)] = sums[0];
}

__kernel __attribute__((reqd_work_group_size(TF_MUMFORD_SHAH_GROUP, 1, 1))) void ms_dual(
    __global const float *vbar, __global float *x, __global float *psiPrevious, __global float *parabola,
    __global float *range, __global float *shift, __global const float *data, __global uint *sweeps,
    const uint width, const uint height, const uint pixels, const uint labels, const float lambda, const float nu,
    const float alpha, const float sigma, const uint maxSweeps, const float tolerance2, const uint warm,
    const uint savePrevious) {
    const uint p = get_global_id(0);
    if (p >= pixels) return;
    const uint rangeSets = labels * (labels + 1) / 2;
    const uint column = p % width, row = p / width;
    float norm2 = 0.0f;
    for (uint k = 0; k < labels; ++k) {
        const float here = vbar[MS_NODE(p, k)];
        const float g0 = column + 1 < width ? vbar[MS_NODE(p + 1, k)] - here : 0.0f;
        const float g1 = row + 1 < height ? vbar[MS_NODE(p + width, k)] - here : 0.0f;
        const float g2 = (k + 1 < labels ? vbar[MS_NODE(p, k + 1)] : 0.0f) - here;
        const float old0 = x[MS_PSI(p, k, 0)], old1 = x[MS_PSI(p, k, 1)], old2 = x[MS_PSI(p, k, 2)];
        if (savePrevious) {
            psiPrevious[MS_PSI(p, k, 0)] = old0;
            psiPrevious[MS_PSI(p, k, 1)] = old1;
            psiPrevious[MS_PSI(p, k, 2)] = old2;
        }
        const float y0 = old0 + sigma * g0, y1 = old1 + sigma * g1, y2 = old2 + sigma * g2;
        norm2 += y0 * y0 + y1 * y1 + y2 * y2;
        x[MS_PSI(p, k, 0)] = y0;
        x[MS_PSI(p, k, 1)] = y1;
        x[MS_PSI(p, k, 2)] = y2;
    }
    if (warm) {
        // x = x0 - sum of increments; the range sets' sums per label via the row-shift scratch.
        for (uint k = 0; k < labels; ++k) {
            DK_SHIFT(k, 0) = 0.0f;
            DK_SHIFT(k, 1) = 0.0f;
        }
        uint s = 0;
        for (uint k1 = 0; k1 < labels; ++k1) {
            float suffixX = 0.0f, suffixY = 0.0f;
            for (uint k2 = labels; k2-- > k1;) {
                suffixX += DK_RANGE(s + k2 - k1, 0);
                suffixY += DK_RANGE(s + k2 - k1, 1);
                DK_SHIFT(k2, 0) += suffixX;
                DK_SHIFT(k2, 1) += suffixY;
            }
            s += labels - k1;
        }
        for (uint k = 0; k < labels; ++k) {
            DK_X(k, 0) -= DK_PARABOLA(k, 0) + DK_SHIFT(k, 0);
            DK_X(k, 1) -= DK_PARABOLA(k, 1) + DK_SHIFT(k, 1);
            DK_X(k, 2) -= DK_PARABOLA(k, 2);
        }
    } else {
        for (uint k = 0; k < labels; ++k)
            for (uint c = 0; c < 3; ++c) DK_PARABOLA(k, c) = 0.0f;
        for (uint set = 0; set < rangeSets; ++set) {
            DK_RANGE(set, 0) = 0.0f;
            DK_RANGE(set, 1) = 0.0f;
        }
    }
    // Birgin-Raydan, as the projection's: change <= (tolerance (1 + |x0|))^2.
    const float bound = 1.0f + sqrt(norm2);
    const float threshold = tolerance2 * bound * bound;
    const float f = data[p];
    uint done = 0;
    while (done < maxSweeps) {
        const float change = dk_sweep(x, parabola, range, shift, p, pixels, labels, rangeSets, f, lambda, nu, alpha);
        ++done;
        if (change <= threshold) break;
    }
    sweeps[p] += done;
}

__kernel __attribute__((reqd_work_group_size(TF_MUMFORD_SHAH_GROUP, 1, 1))) void ms_primal(
    __global float *v, __global float *vbar, __global const float *x, __global const int *fixedLabel,
    __global float *scratch, __global float *partials, const uint width, const uint height, const uint pixels,
    const uint labels, const float tau, const uint measure, const uint ownBegin, const uint ownEnd) {
    // [ownBegin, ownEnd): the pixels the residual sums count (a band's own rows, not its halos).
    __local float sums[TF_MUMFORD_SHAH_GROUP];
    const uint p = get_global_id(0);
    float squares = 0.0f;
    if (p < pixels) {
        const uint column = p % width, row = p / width;
        const int fixed = fixedLabel[p];
        for (uint k = 0; k < labels; ++k) {
            const float old = v[MS_NODE(p, k)];
            float next;
            if (fixed >= 0) {
                next = (int)k <= fixed ? 1.0f : 0.0f;
            } else if (k == 0) {
                next = 1.0f;
            } else {
                // D^T psi, the adjoint of the forward differences with the Neumann border.
                float divergence = -x[MS_PSI(p, k, 2)] + x[MS_PSI(p, k - 1, 2)];
                if (column + 1 < width) divergence -= x[MS_PSI(p, k, 0)];
                if (column > 0) divergence += x[MS_PSI(p - 1, k, 0)];
                if (row + 1 < height) divergence -= x[MS_PSI(p, k, 1)];
                if (row > 0) divergence += x[MS_PSI(p - width, k, 1)];
                next = clamp(old - tau * divergence, 0.0f, 1.0f);
            }
            if (measure) {
                const float change = (old - next) / tau;
                if (p >= ownBegin && p < ownEnd) squares += change * change;
                scratch[MS_NODE(p, k)] = next - vbar[MS_NODE(p, k)];
            }
            vbar[MS_NODE(p, k)] = 2.0f * next - old;
            v[MS_NODE(p, k)] = next;
        }
    }
    ms_group_sum(sums, squares, partials, measure);
}

__kernel __attribute__((reqd_work_group_size(TF_MUMFORD_SHAH_GROUP, 1, 1))) void ms_dual_residual(
    __global const float *x, __global const float *psiPrevious, __global const float *scratch,
    __global float *partials, const uint width, const uint height, const uint pixels, const uint labels,
    const float sigma, const uint ownBegin, const uint ownEnd) {
    __local float sums[TF_MUMFORD_SHAH_GROUP];
    const uint p = get_global_id(0);
    float squares = 0.0f;
    if (p < pixels && p >= ownBegin && p < ownEnd) {
        const uint column = p % width, row = p / width;
        for (uint k = 0; k < labels; ++k) {
            const float here = scratch[MS_NODE(p, k)];
            const float g[3] = {column + 1 < width ? scratch[MS_NODE(p + 1, k)] - here : 0.0f,
                                row + 1 < height ? scratch[MS_NODE(p + width, k)] - here : 0.0f,
                                (k + 1 < labels ? scratch[MS_NODE(p, k + 1)] : 0.0f) - here};
            for (uint c = 0; c < 3; ++c) {
                const float d = (psiPrevious[MS_PSI(p, k, c)] - x[MS_PSI(p, k, c)]) / sigma - g[c];
                squares += d * d;
            }
        }
    }
    ms_group_sum(sums, squares, partials, 1);
}
