// What the device can do at best, so that every kernel's figure can be put beside it (issue 6):
// copy bandwidth (clEnqueueCopyBuffer), a streaming kernel's bandwidth, the floor of one launch
// followed by clFinish (one dispatcher generation cannot be cheaper), and the trilinear sampling
// rate of a volume as a 3D image (hardware filtering) and as a buffer (filtering by hand), the
// two paths the ray caster chooses between. Device-side times from profiling events, medians.
//
//   tierflow_bench_limits [--device D] [--repeats R] [--megabytes M] [--csv FILE]

#include "tools/bench/bench_limits.h"

#include <CL/cl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "dispatcher/cl_error.h"
#include "dispatcher/device.h"
#include "dispatcher/device_context.h"

namespace tierflow::bench {

namespace {

const char *kLimitKernels = R"CLC(
__kernel void stream_copy(__global const float4 *in, __global float4 *out) {
    size_t i = get_global_id(0);
    out[i] = in[i];
}

// Each work-item marches one ray of `steps` samples diagonally through the volume, as the ray
// caster does, and keeps a sum so that nothing is optimised away.
__kernel void sample_image(__read_only image3d_t volume, int steps, __global float *out) {
    const sampler_t linear = CLK_NORMALIZED_COORDS_FALSE | CLK_ADDRESS_CLAMP_TO_EDGE | CLK_FILTER_LINEAR;
    const int gx = get_global_id(0), gy = get_global_id(1);
    const float4 size = (float4)(get_image_width(volume), get_image_height(volume), get_image_depth(volume), 1.0f);
    float4 p = (float4)(gx % (int)size.x + 0.25f, gy % (int)size.y + 0.5f, 0.5f, 0.0f);
    const float4 d = (float4)(0.31f, 0.27f, 0.5f, 0.0f);
    float sum = 0.0f;
    for (int s = 0; s < steps; ++s) {
        sum += read_imagef(volume, linear, p).x;
        p += d;
        p.z = p.z >= size.z ? p.z - size.z : p.z;
        p.x = p.x >= size.x ? p.x - size.x : p.x;
        p.y = p.y >= size.y ? p.y - size.y : p.y;
    }
    out[gy * get_global_size(0) + gx] = sum;
}

float voxel(__global const float *v, int4 n, int x, int y, int z) {
    x = clamp(x, 0, n.x - 1); y = clamp(y, 0, n.y - 1); z = clamp(z, 0, n.z - 1);
    return v[((size_t)z * n.y + y) * n.x + x];
}

__kernel void sample_buffer(__global const float *volume, int4 n, int steps, __global float *out) {
    const int gx = get_global_id(0), gy = get_global_id(1);
    float4 p = (float4)(gx % n.x + 0.25f, gy % n.y + 0.5f, 0.5f, 0.0f);
    const float4 d = (float4)(0.31f, 0.27f, 0.5f, 0.0f);
    float sum = 0.0f;
    for (int s = 0; s < steps; ++s) {
        const float4 q = p - 0.5f;  // image convention: voxel centres at +0.5
        const float4 f = floor(q);
        const float4 t = q - f;
        const int x = (int)f.x, y = (int)f.y, z = (int)f.z;
        const float c00 = mix(voxel(volume, n, x, y, z), voxel(volume, n, x + 1, y, z), t.x);
        const float c10 = mix(voxel(volume, n, x, y + 1, z), voxel(volume, n, x + 1, y + 1, z), t.x);
        const float c01 = mix(voxel(volume, n, x, y, z + 1), voxel(volume, n, x + 1, y, z + 1), t.x);
        const float c11 = mix(voxel(volume, n, x, y + 1, z + 1), voxel(volume, n, x + 1, y + 1, z + 1), t.x);
        sum += mix(mix(c00, c10, t.y), mix(c01, c11, t.y), t.z);
        p += d;
        p.z = p.z >= n.z ? p.z - n.z : p.z;
        p.x = p.x >= n.x ? p.x - n.x : p.x;
        p.y = p.y >= n.y ? p.y - n.y : p.y;
    }
    out[gy * get_global_size(0) + gx] = sum;
}
)CLC";

double median(std::vector<double> values) {
    std::sort(values.begin(), values.end());
    return values.empty() ? 0.0 : values[values.size() / 2];
}

/// Seconds between the event's start and end on the device.
double eventSeconds(cl_event event) {
    cl_ulong start = 0, end = 0;
    TF_CHECK_CL(clWaitForEvents(1, &event));
    TF_CHECK_CL(clGetEventProfilingInfo(event, CL_PROFILING_COMMAND_START, sizeof start, &start, nullptr));
    TF_CHECK_CL(clGetEventProfilingInfo(event, CL_PROFILING_COMMAND_END, sizeof end, &end, nullptr));
    clReleaseEvent(event);
    return double(end - start) * 1e-9;
}

/// Median device time of `repeats` runs of `enqueue` (which returns its event), after one warm-up.
template <typename Enqueue>
double timed(int repeats, Enqueue enqueue) {
    eventSeconds(enqueue());
    std::vector<double> seconds;
    for (int r = 0; r < repeats; ++r) seconds.push_back(eventSeconds(enqueue()));
    return median(seconds);
}

struct Row {
    std::string name, unit;
    double value;
};

}  // namespace

int runDeviceLimitsBenchmark(int argc, char **argv) {
    std::string specification, csvFile;
    int repeats = 7;
    size_t megabytes = 0;  // 0: 256 MiB on a GPU, 64 MiB elsewhere
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) throw std::invalid_argument(arg + " needs a value");
            return argv[++i];
        };
        if (arg == "--device") specification = next();
        else if (arg == "--repeats") repeats = std::max(1, std::stoi(next()));
        else if (arg == "--megabytes") megabytes = size_t(std::max(1, std::stoi(next())));
        else if (arg == "--csv") csvFile = next();
        else throw std::invalid_argument("unknown option '" + arg + "' (options: --device D --repeats R --megabytes M --csv FILE)");
    }
    const Device device = selectDevices(specification).front();
    DeviceContext context(device);
    cl_command_queue queue = context.queue();
    if (megabytes == 0) megabytes = device.caps.type == DeviceType::Gpu ? 256 : 64;
    megabytes = std::min<size_t>(megabytes, size_t(device.caps.maxAllocBytes >> 20) / 2);
    const size_t bytes = megabytes << 20;

    std::vector<Row> rows;
    Buffer source = context.createBuffer("limits source", bytes), target = context.createBuffer("limits target", bytes);
    const float zero = 0.0f;
    context.fill(source, &zero, sizeof zero, 0, bytes);
    context.finish();
    const double copySeconds = timed(repeats, [&] {
        cl_event event;
        TF_CHECK_CL(clEnqueueCopyBuffer(queue, source.get(), target.get(), 0, 0, bytes, 0, nullptr, &event));
        return event;
    });
    rows.push_back({"copy bandwidth (read + write)", "GB/s", 2.0 * double(bytes) / copySeconds * 1e-9});

    Kernel copyKernel = context.programs().createKernel(kLimitKernels, "", "stream_copy");
    KernelArgs(copyKernel.get()).add(source).add(target);
    const size_t float4s = bytes / 16;
    const double streamSeconds = timed(repeats, [&] {
        cl_event event;
        TF_CHECK_CL(clEnqueueNDRangeKernel(queue, copyKernel.get(), 1, nullptr, &float4s, nullptr, 0, nullptr, &event));
        return event;
    });
    rows.push_back({"streaming kernel (read + write)", "GB/s", 2.0 * double(bytes) / streamSeconds * 1e-9});

    // The launch floor is host time: enqueue plus clFinish, as the dispatcher pays it.
    rows.push_back({"launch + clFinish", "us", launchFloorSeconds(context, 20 * repeats) * 1e6});

    // A volume the size of the MRI head (128 x 128 x 84), smooth values.
    const int nx = 128, ny = 128, nz = 84, steps = 256;
    std::vector<float> voxels(size_t(nx) * ny * nz);
    for (size_t i = 0; i < voxels.size(); ++i) voxels[i] = 0.5f + 0.5f * std::sin(0.001f * float(i));
    const size_t rays[2] = {device.caps.type == DeviceType::Gpu ? size_t(1024) : size_t(256),
                            device.caps.type == DeviceType::Gpu ? size_t(1024) : size_t(256)};
    const double samples = double(rays[0]) * double(rays[1]) * steps;
    Buffer sums = context.createBuffer("limits sums", rays[0] * rays[1] * sizeof(float));
    Buffer volumeBuffer = context.createBuffer("limits volume", voxels.size() * sizeof(float),
                                               CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, voxels.data());
    Kernel bufferKernel = context.programs().createKernel(kLimitKernels, "", "sample_buffer");
    const cl_int4 extent{{nx, ny, nz, 1}};
    KernelArgs(bufferKernel.get()).add(volumeBuffer).add(extent).add(cl_int(steps)).add(sums);
    const double bufferSeconds = timed(repeats, [&] {
        cl_event event;
        TF_CHECK_CL(clEnqueueNDRangeKernel(queue, bufferKernel.get(), 2, nullptr, rays, nullptr, 0, nullptr, &event));
        return event;
    });
    rows.push_back({"trilinear samples, buffer (by hand)", "Gsamples/s", samples / bufferSeconds * 1e-9});
    if (device.caps.images) {
        Image image = context.createImage3D("limits image", nx, ny, nz, voxels.data());
        Kernel imageKernel = context.programs().createKernel(kLimitKernels, "", "sample_image");
        cl_mem imageHandle = image.get();
        TF_CHECK_CL(clSetKernelArg(imageKernel.get(), 0, sizeof imageHandle, &imageHandle));
        const cl_int stepCount = steps;
        TF_CHECK_CL(clSetKernelArg(imageKernel.get(), 1, sizeof stepCount, &stepCount));
        cl_mem sumsHandle = sums.get();
        TF_CHECK_CL(clSetKernelArg(imageKernel.get(), 2, sizeof sumsHandle, &sumsHandle));
        const double imageSeconds = timed(repeats, [&] {
            cl_event event;
            TF_CHECK_CL(clEnqueueNDRangeKernel(queue, imageKernel.get(), 2, nullptr, rays, nullptr, 0, nullptr, &event));
            return event;
        });
        rows.push_back({"trilinear samples, 3D image (hardware)", "Gsamples/s", samples / imageSeconds * 1e-9});
    }

    std::printf("device limits of %s (%s), %zu MiB buffers, medians of %d\n", device.caps.name.c_str(),
                device.caps.driverVersion.c_str(), megabytes, repeats);
    for (const Row &row : rows) std::printf("  %-40s %12.3f %s\n", row.name.c_str(), row.value, row.unit.c_str());
    if (!csvFile.empty()) {
        std::ofstream csv(csvFile);
        csv << "device,driver,measure,value,unit\n";
        for (const Row &row : rows)
            csv << '"' << device.caps.name << "\",\"" << device.caps.driverVersion << "\",\"" << row.name << "\","
                << row.value << ',' << row.unit << '\n';
        if (!csv) throw std::runtime_error(csvFile + ": cannot write");
    }
    return 0;
}

}  // namespace tierflow::bench

#ifndef TIERFLOW_BENCH_LIBRARY
int main(int argc, char **argv) {
    try {
        return tierflow::bench::runDeviceLimitsBenchmark(argc, argv);
    } catch (const std::exception &error) {
        std::fprintf(stderr, "tierflow_bench_limits: %s\n", error.what());
        return 1;
    }
}
#endif
