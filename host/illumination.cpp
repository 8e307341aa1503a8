// Host side of cl/illumination.cl: the sweep geometry, the per-device buffers and the two
// procedures (packages, sweep).

#include "host/illumination.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>

#include "host/camera.h"
#include "host/illumination_setup.h"
#include "host/input_error.h"
#include "host/raycast_setup.h"
#include "host/scene_arguments.h"
#include "tierflow/cl/common.cl.h"
#include "tierflow/cl/illumination.cl.h"
#include "tierflow/cl/raycast.cl.h"

namespace tierflow {

std::string to_string(IlluminationMethod method) {
    return method == IlluminationMethod::Packages ? "packages" : "sweep";
}

GlobalIlluminationSettings GlobalIlluminationSettings::fromScene(const Scene &scene) {
    GlobalIlluminationSettings global;
    global.method = scene.method;
    global.pixelsPerPackage = scene.pixelsPerPackage;
    global.scattering = scene.scattering;
    return global;
}

namespace {

using namespace raycast_detail;
using namespace illumination_detail;

struct IlluminationPackage {
    cl_uint fragment, step;
    cl_uint unused0 = 0, unused1 = 0;
};
static_assert(sizeof(IlluminationPackage) == 16);

struct IlluminationLinePackage {
    cl_uint chunk, step;
    cl_uint unused0 = 0, unused1 = 0;
};
static_assert(sizeof(IlluminationLinePackage) == 16);

/// Work-items per sweep package: a chunk of the scan line.
constexpr int kSweepChunk = 64;
/// The shadow buffers (one allocation) may take at most this much, and no more than the device allows.
constexpr size_t kMaxShadowBytes = size_t(2) << 30;

/// Per light (sweep pass): its shadow arrays and scan-line tables.
struct PassResources {
    Buffer shadow, offsets, sigma;
};

struct DeviceResources : VolumeUploads {
    Buffer output;
    std::vector<PassResources> passes;
};

/// The arguments of one light's sweep.
struct PassArguments {
    std::vector<cl_int> offsets;
    std::vector<cl_float> sigma;
    cl_int4 sweep{}, fragments{};
    cl_float4 depth{};
    cl_int4 pass{};
};

struct FrameArguments : SceneArguments {
    cl_float4 forward{};
    cl_uint pixelsPerPackage = 1;
    std::vector<PassArguments> passes;
    size_t currentPass = 0;  ///< the pass the running event binds
};

/// Folds the report of a later light's pass into the frame's: the passes ran one after
/// another, so counts and times add up.
void mergeReport(RunReport &frame, const RunReport &pass) {
    const double overhead = frame.overheadSecondsPerGeneration * double(frame.generations) +
                            pass.overheadSecondsPerGeneration * double(pass.generations);
    frame.generations += pass.generations;
    frame.queueGrowths += pass.queueGrowths;
    frame.wallSeconds += pass.wallSeconds;
    frame.setupSeconds += pass.setupSeconds;
    frame.deviceSeconds += pass.deviceSeconds;
    frame.overheadSecondsPerGeneration = frame.generations > 0 ? overhead / double(frame.generations) : 0.0;
    for (const ProcedureStatistics &procedure : pass.procedures) {
        auto same = std::find_if(frame.procedures.begin(), frame.procedures.end(),
                                 [&](const ProcedureStatistics &p) { return p.name == procedure.name; });
        if (same == frame.procedures.end()) {
            frame.procedures.push_back(procedure);
            continue;
        }
        same->packages += procedure.packages;
        same->launches += procedure.launches;
        same->deferred += procedure.deferred;
        same->dropped += procedure.dropped;
        same->deviceSeconds += procedure.deviceSeconds;
    }
    for (const DeviceStatistics &device : pass.devices) {
        auto same = std::find_if(frame.devices.begin(), frame.devices.end(),
                                 [&](const DeviceStatistics &d) { return d.device == device.device; });
        if (same == frame.devices.end()) {
            frame.devices.push_back(device);
            continue;
        }
        same->generations += device.generations;
        same->deviceSeconds += device.deviceSeconds;
        same->wallSeconds += device.wallSeconds;
        same->setupSeconds += device.setupSeconds;
    }
    frame.placement.insert(frame.placement.end(), pass.placement.begin(), pass.placement.end());
}

}  // namespace

struct GlobalIlluminator::Impl {
    Executor &executor;
    Volume volume;
    TransferFunction transferFunction;
    std::vector<glm::vec4> table;
    std::array<double, 2> tableRange{0.0, 0.0};
    bool volumeHasNaN = false;
    std::mutex mutex;
    std::map<DeviceContext *, DeviceResources> resources;
    std::map<std::string, std::unique_ptr<Graph>> graphs;
    FrameArguments frame;

    Impl(Executor &executor, const Volume &volume, const TransferFunction &transferFunction)
        : executor(executor), volume(volume), transferFunction(transferFunction) {
        table = bakeTable(this->volume, this->transferFunction, tableRange);
        volumeHasNaN = std::any_of(this->volume.values.begin(), this->volume.values.end(),
                                   [](float value) { return std::isnan(value); });
    }

    static void ensure(DeviceContext &device, Buffer &buffer, const std::string &name, size_t bytes, cl_mem_flags flags) {
        if (!buffer || buffer.bytes() != bytes) buffer = device.createBuffer(name, std::max<size_t>(bytes, 16), flags);
    }

    DeviceResources &resourcesFor(DeviceContext &device) {
        const FrameArguments &f = frame;
        DeviceResources &r = resources[&device];
        r.prepare(device, volume, table, f);
        ensure(device, r.output, "global illumination image", size_t(f.width) * f.height * sizeof(cl_float4),
               CL_MEM_WRITE_ONLY);
        // Never cleared: a fragment's first pixel reads nothing, and every later pixel reads
        // only bins its predecessor wrote.
        if (r.passes.size() < f.passes.size()) r.passes.resize(f.passes.size());
        const PassArguments &a = f.passes[f.currentPass];
        PassResources &p = r.passes[f.currentPass];
        ensure(device, p.shadow, "shadow arrays",
               2 * size_t(a.fragments.s[1]) * size_t(a.fragments.s[2]) * sizeof(cl_float4), CL_MEM_READ_WRITE);
        ensure(device, p.offsets, "scan-line offsets", a.offsets.size() * sizeof(cl_int), CL_MEM_READ_ONLY);
        ensure(device, p.sigma, "scan-line light travel", a.sigma.size() * sizeof(cl_float), CL_MEM_READ_ONLY);
        device.write(p.offsets, a.offsets.data(), a.offsets.size() * sizeof(cl_int));
        device.write(p.sigma, a.sigma.data(), a.sigma.size() * sizeof(cl_float));
        return r;
    }

    void bind(DeviceContext &device, KernelArgs &args) {
        std::lock_guard lock(mutex);
        DeviceResources &r = resourcesFor(device);
        const FrameArguments &f = frame;
        addSceneArguments(args, r.output, f, r, table, tableRange, 1.0f);  // early termination: off
        const PassArguments &a = f.passes[f.currentPass];
        const PassResources &p = r.passes[f.currentPass];
        args.add(p.shadow).add(p.offsets).add(p.sigma).add(a.sweep).add(a.fragments).add(a.depth).add(f.forward);
        args.add(a.pass).add(f.pixelsPerPackage);
    }

    Task taskFor(IlluminationMethod method, int groupSize, const std::string &options, Graph *&graphOut) {
        const bool packages = method == IlluminationMethod::Packages;
        const std::string name = packages ? "illumination_packages" : "illumination_sweep";
        const std::string key = name + "|" + std::to_string(groupSize) + "|" + options;
        auto &graph = graphs[key];
        if (!graph) {
            graph = std::make_unique<Graph>();
            const std::string source = std::string(cl_source::common) + "\n" + std::string(cl_source::raycast) +
                                       "\n" + std::string(cl_source::illumination);
            Procedure procedure(name, source, name, packages ? sizeof(IlluminationPackage) : sizeof(IlluminationLinePackage));
            procedure.workGroupPerPackage(size_t(packages ? groupSize : kSweepChunk));
            procedure.buildOptions(options + " -DIL_GROUP_SIZE=" + std::to_string(groupSize))
                .bind([this](DeviceContext &device, KernelArgs &args) { bind(device, args); });
            graph->add(std::move(procedure));
        }
        graphOut = graph.get();
        return graph->task(name);
    }
};

GlobalIlluminator::GlobalIlluminator(Executor &executor, const Volume &volume, const TransferFunction &transferFunction)
    : impl_(std::make_unique<Impl>(executor, volume, transferFunction)) {
    if (volume.voxelCount() == 0 || volume.values.size() != volume.voxelCount())
        throw InputError("global illumination: volume " + volume.source + " has no samples or the wrong number of them");
}

GlobalIlluminator::~GlobalIlluminator() = default;

RgbaImage GlobalIlluminator::render(const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                                    RunReport *report, ShadowMapImage *shadowMap) {
    validate(settings);
    if (global.pixelsPerPackage < 1)
        throw InputError("pixels_per_package: " + std::to_string(global.pixelsPerPackage) + " must be >= 1");
    if (global.groupSize < 32 || global.groupSize > 1024 || (global.groupSize & (global.groupSize - 1)) != 0)
        throw InputError("group size: " + std::to_string(global.groupSize) + " must be a power of two in [32, 1024]");
    if (!(global.scattering >= 0.0 && global.scattering <= 1.0))
        throw InputError("scattering: " + std::to_string(global.scattering) + " is not in [0, 1]");
    Impl &impl = *impl_;
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = clippingBox(impl.volume);
    const double step = sampleStep(impl.volume, settings.stepVoxels);
    const auto lights = shadingLights(settings);

    size_t maxBytes = kMaxShadowBytes;
    for (size_t d = 0; d < impl.executor.deviceCount(); ++d)
        maxBytes = std::min<size_t>(maxBytes, size_t(impl.executor.device(d).caps().maxAllocBytes));  // one buffer
    // One sweep per light, each with its own scan direction and shadow arrays (cl/illumination.cl).
    const size_t passCount = shadowPassCount(settings);
    std::vector<ShadowGeometry> geometries;
    for (size_t light = 0; light < passCount; ++light)
        geometries.push_back(makeShadowGeometry(plane, settings.width, settings.height, box, settings, step,
                                                impl.transferFunction.unitDistance, maxBytes, light));

    FrameArguments &f = impl.frame;
    fillSceneArguments(f, impl.volume, impl.transferFunction, settings,
                       sampleWithImages(impl.executor, impl.volume, impl.volumeHasNaN, settings.sampling));
    f.forward = float4Of(plane.forward, global.scattering);
    f.pixelsPerPackage = cl_uint(global.pixelsPerPackage);
    f.passes.assign(passCount, PassArguments{});
    for (size_t light = 0; light < passCount; ++light) {
        const ShadowGeometry &g = geometries[light];
        PassArguments &a = f.passes[light];
        a.offsets.assign(g.offsets.begin(), g.offsets.end());
        a.sigma.assign(g.sigma.begin(), g.sigma.end());
        a.sweep = cl_int4{{g.majorIsX ? 1 : 0, g.majorSign, g.majorSize, g.minorSize}};
        a.fragments = cl_int4{{g.fragmentBase, g.fragmentCount, g.bins, 0}};
        a.depth = cl_float4{{float(g.zNear), float(g.dz), float(g.lightDepth), float(g.inverseUnit)}};
        a.pass = cl_int4{{cl_int(light), light == 0 ? 1 : 0, cl_int(passCount), 0}};
    }

    std::string options = std::string("-DTF_SAMPLE_IMAGE=") + (f.sampleImage ? "1" : "0") +
                          " -DTF_SHADING=" + (settings.shading.enabled ? "1" : "0") +
                          " -DTF_LIGHT_COUNT=" + std::to_string(lights.size()) + " -DTF_EARLY_TERMINATION=0";
    Graph *graph = nullptr;
    const Task task = impl.taskFor(global.method, global.groupSize, options, graph);

    RgbaImage image(settings.width, settings.height);
    RgbaImage passImage(settings.width, settings.height);
    RunReport combined;
    for (size_t light = 0; light < passCount; ++light) {
        const ShadowGeometry &g = geometries[light];
        f.currentPass = light;
        // One event on one device: the fragments share nothing, but their shadow arrays live in
        // one device's buffer. The passes run one after another and share the output buffer.
        Event event(*graph, "global illumination frame");
        size_t packageCount = 0;
        if (global.method == IlluminationMethod::Packages) {
            std::vector<IlluminationPackage> packages;
            for (int fragment = 0; fragment < g.fragmentCount; ++fragment) {
                const int first = g.firstStep(fragment);
                if (first >= 0) packages.push_back({cl_uint(fragment), cl_uint(first)});
            }
            packageCount = packages.size();
            event.add(task, packages);
        } else {
            std::vector<IlluminationLinePackage> packages;
            const int chunks = (g.fragmentCount + kSweepChunk - 1) / kSweepChunk;
            for (int chunk = 0; chunk < chunks; ++chunk) packages.push_back({cl_uint(chunk), 0u});
            packageCount = packages.size();
            event.add(task, packages);
        }
        event.cost(double(settings.width) * settings.height * g.bins);
        RunReport run = impl.executor.run(event);
        if (run.outcome != RunOutcome::Drained)
            throw std::runtime_error("global illumination: the dispatcher stopped the frame early (" +
                                     to_string(run.outcome) + ")");
        if (packageCount > 0 && run.placement.empty())
            throw std::runtime_error("global illumination: the dispatcher's report places no package");
        DeviceContext &device = impl.executor.device(packageCount > 0 ? run.placement.front().device : 0);
        DeviceResources &r = impl.resources.at(&device);
        RgbaImage &target = light == 0 ? image : passImage;
        if (packageCount > 0) device.read(r.output, target.pixels.data(), target.pixels.size() * sizeof(glm::vec4));
        // Later passes add their colour; the opacity is pass 0's (every pass composites the
        // same opacities, and only pass 0 adds the background).
        if (light > 0)
            for (size_t i = 0; i < image.pixels.size(); ++i)
                image.pixels[i] += glm::vec4(glm::vec3(passImage.pixels[i]), 0.0f);
        if (shadowMap && light == 0) {
            // Each fragment's final array is the one its last in-image step wrote.
            shadowMap->fragments = g.fragmentCount;
            shadowMap->bins = g.bins;
            std::vector<glm::vec4> both(2 * size_t(g.fragmentCount) * g.bins);
            device.read(r.passes[light].shadow, both.data(), both.size() * sizeof(glm::vec4));
            shadowMap->entries.assign(size_t(g.fragmentCount) * g.bins, glm::vec4(0.0f));
            for (int fragment = 0; fragment < g.fragmentCount; ++fragment) {
                int last = -1, x = 0, y = 0;
                for (int s = 0; s < g.majorSize; ++s)
                    if (g.pixel(fragment, s, x, y)) last = s;
                if (last < 0) continue;
                const size_t from = (size_t(last & 1) * g.fragmentCount + fragment) * g.bins;
                std::copy_n(both.begin() + std::ptrdiff_t(from), g.bins,
                            shadowMap->entries.begin() + std::ptrdiff_t(size_t(fragment) * g.bins));
            }
        }
        if (light == 0)
            combined = std::move(run);
        else
            mergeReport(combined, run);
    }
    if (report) *report = std::move(combined);
    return image;
}

}  // namespace tierflow
