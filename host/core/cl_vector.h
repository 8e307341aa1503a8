#pragma once
// Host vectors (glm, double) in the OpenCL vector types the kernels' arguments take.

#include <CL/cl.h>
#include <glm/glm.hpp>

namespace tierflow {

inline cl_float4 float4Of(glm::dvec3 v, double w = 0.0) {
    cl_float4 out;
    out.s[0] = float(v.x);
    out.s[1] = float(v.y);
    out.s[2] = float(v.z);
    out.s[3] = float(w);
    return out;
}

inline cl_float4 float4Of(glm::dvec4 v) { return float4Of(glm::dvec3(v), v.w); }

}  // namespace tierflow
