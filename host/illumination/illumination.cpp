// Host side of cl/illumination.cl: the sweep geometry, the per-device buffers and the two
// procedures (packages, sweep).

#include "host/illumination/illumination.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>

#include "dispatcher/build_options.h"
#include "host/core/camera.h"
#include "host/core/device_image.h"
#include "host/io/image_io.h"
#include "host/illumination/illumination_setup.h"
#include "host/core/input_error.h"
#include "host/raycast/raycast_setup.h"
#include "host/raycast/scene_arguments.h"
#include "tierflow/cl/common.cl.h"
#include "tierflow/cl/illumination.cl.h"
#include "tierflow/cl/raycast.cl.h"

namespace tierflow {

std::string to_string(IlluminationMethod method) {
    return method == IlluminationMethod::Packages ? "packages" : "sweep";
}

namespace {

using namespace raycast_detail;
using namespace illumination_detail;

// Device layouts in cl/illumination.cl, padded to 16 bytes like every package of the wing.
struct IlluminationPackage {
    cl_uint group, step;
    cl_uint padding[2] = {0, 0};
};
struct IlluminationLinePackage {
    cl_uint chunk, step;
    cl_uint padding[2] = {0, 0};
};
static_assert(sizeof(IlluminationPackage) == 16 && sizeof(IlluminationLinePackage) == 16);

/// Work-items per sweep package: a chunk of the scan line.
constexpr int kSweepChunk = 64;
/// The shadow buffers (one allocation) may take at most this much, and no more than the device allows.
constexpr size_t kMaxShadowBytes = size_t(2) << 30;

/// Per light (sweep pass): its shadow arrays and scan-line tables.
struct PassResources {
    Buffer shadow, offsets, rate;
    uint64_t tablesFrame = 0;  // the frame whose scan-line tables offsets and rate hold
};

struct DeviceResources : VolumeUploads {
    Buffer output;
    std::vector<PassResources> passes;
};

/// The arguments of one light's sweep.
struct PassArguments {
    std::vector<cl_int> offsets;
    std::vector<cl_float> rate;
    cl_int4 sweep{}, fragments{};
    cl_float4 depth{};
    cl_int4 pass{};
};

struct FrameArguments : SceneArguments {
    cl_float4 forward{};
    cl_uint pixelsPerPackage = 1;
    std::vector<PassArguments> passes;
    size_t currentPass = 0;  ///< the pass the running event binds
    uint64_t frameNumber = 0;  ///< counts render() calls: the scan-line tables go up once a frame
};

/// A frame cut by its deadline: every pixel the sweep had not reached becomes NaN in all four
/// channels. Each dropped package names its groups (one for packages, a chunk of them for the
/// sweep) and the step it would have taken next; those groups' pixels from that step on were
/// never written.
void markUnreached(RgbaImage &image, const ShadowGeometry &g, const RunReport &run, IlluminationMethod method) {
    const bool packages = method == IlluminationMethod::Packages;
    const char *name = packages ? "illumination_packages" : "illumination_sweep";
    const glm::vec4 unreached(std::numeric_limits<float>::quiet_NaN());
    for (const ProcedureStatistics &procedure : run.procedures) {
        if (procedure.name != name) continue;
        constexpr size_t recordBytes = sizeof(IlluminationPackage);  // both records are 16 bytes
        for (size_t offset = 0; offset + recordBytes <= procedure.droppedRecords.size(); offset += recordBytes) {
            cl_uint words[2];
            std::memcpy(words, procedure.droppedRecords.data() + offset, sizeof(words));
            const int firstGroup = packages ? int(words[0]) : int(words[0]) * kSweepChunk;
            const int groupEnd = std::min(g.groupCount, firstGroup + (packages ? 1 : kSweepChunk));
            for (int group = firstGroup; group < groupEnd; ++group)
                for (int fragment = group * g.fragmentsPerArray;
                     fragment < std::min(g.fragmentCount, (group + 1) * g.fragmentsPerArray); ++fragment)
                    for (int step = int(words[1]), x = 0, y = 0; step < g.majorSize; ++step)
                        if (g.pixel(fragment, step, x, y)) image.at(x, y) = unreached;
        }
    }
}

/// Calls visit(x, y) for every in-image pixel of groups [firstGroup, endGroup).
template <typename Visit>
void forEachPixel(const ShadowGeometry &g, int firstGroup, int endGroup, Visit &&visit) {
    const int endFragment = std::min(g.fragmentCount, endGroup * g.fragmentsPerArray);
    for (int fragment = firstGroup * g.fragmentsPerArray; fragment < endFragment; ++fragment) {
        int x = 0, y = 0;
        for (int step = 0; step < g.majorSize; ++step)
            if (g.pixel(fragment, step, x, y)) visit(x, y);
    }
}

/// A part of one light's sweep (IlluminationPart): the units' pixel counts cut by part.cut, the
/// initial packages (and their first groups) outside this part's units dropped, and every pixel
/// marked with its part. `packageFirstGroup[i]` is unit i's first group, `groupsPerPackage` its size.
template <typename Package>
void keepPart(const ShadowGeometry &g, const IlluminationPart &part, int width, int groupsPerPackage,
              std::vector<Package> &packages, std::vector<int> &packageFirstGroup, std::vector<uint16_t> &pixelPart,
              std::vector<size_t> &bounds) {
    const size_t units = packageFirstGroup.size();
    std::vector<double> unitPixels(units, 0.0);
    for (size_t u = 0; u < units; ++u)
        forEachPixel(g, packageFirstGroup[u], packageFirstGroup[u] + groupsPerPackage,
                     [&](int, int) { unitPixels[u] += 1.0; });
    bounds = part.cut(unitPixels);
    if (bounds.size() < 2 || size_t(part.part) + 1 >= bounds.size() || bounds.back() != units)
        throw std::logic_error("global illumination: the parts' cut does not cover the sweep's units");
    if (bounds.size() - 1 > size_t(UINT16_MAX) + 1)  // parts are numbered in 16 bits
        throw std::logic_error("global illumination: more than 65535 parts");
    for (size_t p = 0; p + 1 < bounds.size(); ++p)
        for (size_t u = bounds[p]; u < bounds[p + 1]; ++u)
            forEachPixel(g, packageFirstGroup[u], packageFirstGroup[u] + groupsPerPackage,
                         [&](int x, int y) { pixelPart[size_t(y) * size_t(width) + size_t(x)] = uint16_t(p); });
    const size_t first = bounds[size_t(part.part)], end = bounds[size_t(part.part) + 1];
    packages = std::vector<Package>(packages.begin() + std::ptrdiff_t(first), packages.begin() + std::ptrdiff_t(end));
    packageFirstGroup =
        std::vector<int>(packageFirstGroup.begin() + std::ptrdiff_t(first), packageFirstGroup.begin() + std::ptrdiff_t(end));
}

}  // namespace

struct GlobalIlluminator::Impl : BakedVolume {
    Executor &executor;
    std::mutex mutex;
    std::map<DeviceContext *, DeviceResources> resources;
    std::map<std::string, std::unique_ptr<Graph>> graphs;
    FrameArguments frame;
    EncodedReadback encoded;  // renderEncoded's conversion on the device
    // Set by renderPart for the one render() it runs: the part to render and where its passes go.
    const IlluminationPart *part = nullptr;
    PartialIllumination *partial = nullptr;

    Impl(Executor &executor, const Volume &volume, const TransferFunction &transferFunction)
        : BakedVolume(volume, transferFunction), executor(executor) {}

    static void ensure(DeviceContext &device, Buffer &buffer, const std::string &name, size_t bytes, cl_mem_flags flags) {
        if (!buffer || buffer.bytes() != bytes) buffer = device.createBuffer(name, std::max<size_t>(bytes, 16), flags);
    }

    DeviceResources &resourcesFor(DeviceContext &device) {
        const FrameArguments &f = frame;
        DeviceResources &r = resources[&device];
        r.prepare(device, *this, f);
        ensure(device, r.output, "global illumination image", size_t(f.width) * f.height * sizeof(cl_float4),
               CL_MEM_WRITE_ONLY);
        // Never cleared: a fragment's first pixel reads nothing, and every later pixel reads
        // only bins its predecessor wrote.
        if (r.passes.size() < f.passes.size()) r.passes.resize(f.passes.size());
        const PassArguments &a = f.passes[f.currentPass];
        PassResources &p = r.passes[f.currentPass];
        ensure(device, p.shadow, "shadow arrays",
               2 * size_t(a.pass.s[3]) * size_t(a.fragments.s[3]) * sizeof(cl_float4), CL_MEM_READ_WRITE);
        ensure(device, p.offsets, "scan-line offsets", a.offsets.size() * sizeof(cl_int), CL_MEM_READ_ONLY);
        ensure(device, p.rate, "scan-line lateral rate", a.rate.size() * sizeof(cl_float), CL_MEM_READ_ONLY);
        // bind() runs every generation; the tables change only with the frame's geometry.
        if (p.tablesFrame != f.frameNumber) {
            device.write(p.offsets, a.offsets.data(), a.offsets.size() * sizeof(cl_int));
            device.write(p.rate, a.rate.data(), a.rate.size() * sizeof(cl_float));
            p.tablesFrame = f.frameNumber;
        }
        return r;
    }

    void bind(DeviceContext &device, KernelArgs &args) {
        std::lock_guard lock(mutex);
        DeviceResources &r = resourcesFor(device);
        const FrameArguments &f = frame;
        addSceneArguments(args, r.output, f, r, table, tableRange, 1.0f);  // early termination: off
        const PassArguments &a = f.passes[f.currentPass];
        const PassResources &p = r.passes[f.currentPass];
        args.add(p.shadow).add(p.offsets).add(p.rate).add(a.sweep).add(a.fragments).add(a.depth).add(f.forward);
        args.add(a.pass).add(f.pixelsPerPackage);
    }

    Task taskFor(IlluminationMethod method, int groupSize, const BuildOptions &options, Graph *&graphOut) {
        const bool packages = method == IlluminationMethod::Packages;
        const std::string name = packages ? "illumination_packages" : "illumination_sweep";
        const std::string key = name + "|" + std::to_string(groupSize) + "|" + options.str();
        auto &graph = graphs[key];
        if (!graph) {
            graph = std::make_unique<Graph>();
            const std::string source = std::string(cl_source::common) + "\n" + std::string(cl_source::raycast) +
                                       "\n" + std::string(cl_source::illumination);
            Procedure procedure(name, source, name, packages ? sizeof(IlluminationPackage) : sizeof(IlluminationLinePackage));
            procedure.workGroupPerPackage(size_t(packages ? groupSize : kSweepChunk));
            procedure.buildOptions(BuildOptions(options).define("TF_ILLUMINATION_GROUP_SIZE", groupSize).str())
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

void GlobalIlluminator::setTransferFunction(const TransferFunction &transferFunction) {
    impl_->setTransferFunction(transferFunction);
}

// About 150 lines, kept whole on purpose: one frame is one sequence (shadow geometry per light, a
// graph per method, tier one's split over devices, the merge by fragment) whose steps share the
// frame's arguments; cut apart, each piece would take most of them as parameters.
RgbaImage GlobalIlluminator::render(const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                                    RunReport *report, ShadowMapImage *shadowMap) {
    validate(settings);
    illumination_detail::validate(global);
    Impl &impl = *impl_;
    const ViewPlane plane = makeViewPlane(settings.camera, settings.width, settings.height);
    const auto box = clippingBox(impl.volume);
    const double step = sampleStep(impl.volume, settings.stepVoxels);
    shadingLights(settings);  // a bad light direction is the error reported, before any geometry's

    size_t maxBytes = kMaxShadowBytes;
    // The packages' work-group: as asked, halved until every device runs it (work-group size, and
    // the kernel's 36 bytes of local memory per work-item; cl/illumination.cl).
    int groupSize = global.groupSize;
    for (size_t d = 0; d < impl.executor.deviceCount(); ++d) {
        const DeviceCapabilities &caps = impl.executor.device(d).caps();
        maxBytes = std::min<size_t>(maxBytes, size_t(caps.maxAllocBytes));  // one buffer
        while (groupSize > 32 && (size_t(groupSize) > caps.maxWorkGroupSize ||
                                  36 * cl_ulong(groupSize) + 1024 > caps.localMemBytes))
            groupSize /= 2;
    }
    // One sweep per light, each with its own scan direction and shadow arrays (cl/illumination.cl).
    const size_t passCount = shadowPassCount(settings);
    std::vector<ShadowGeometry> geometries;
    for (size_t light = 0; light < passCount; ++light)
        geometries.push_back(makeShadowGeometry(plane, settings.width, settings.height, box, settings, step,
                                                impl.transferFunction.unitDistance, maxBytes, light, global));

    FrameArguments &f = impl.frame;
    fillSceneArguments(f, impl, settings,
                       sampleWithImages(impl.executor, impl.volume, impl.volumeHasNaN, settings.sampling));
    f.forward = float4Of(plane.forward, global.scattering);
    f.pixelsPerPackage = cl_uint(global.pixelsPerPackage);
    f.passes.assign(passCount, PassArguments{});
    ++f.frameNumber;
    for (size_t light = 0; light < passCount; ++light) {
        const ShadowGeometry &g = geometries[light];
        PassArguments &a = f.passes[light];
        a.offsets.assign(g.offsets.begin(), g.offsets.end());
        a.rate.assign(g.rate.begin(), g.rate.end());
        a.sweep = cl_int4{{g.majorIsX ? 1 : 0, g.majorSign, g.majorSize, g.minorSize}};
        a.fragments = cl_int4{{g.fragmentBase, g.fragmentCount, g.bins, g.storedBins}};
        a.depth = cl_float4{{float(g.zNear), float(g.dz), float(g.lightDepth), float(g.inverseUnit)}};
        a.pass = cl_int4{{cl_int(light), light == 0 ? 1 : 0, cl_int(passCount), g.groupCount}};
    }

    BuildOptions options = sceneDefines(f, settings, false);  // early termination: off, as in bind()
    options.define("TF_ILLUMINATION_MERGE_FRAGMENTS", global.fragmentsPerArray).define("TF_ILLUMINATION_MERGE_DEPTH", global.samplesPerBin);
    Graph *graph = nullptr;
    const Task task = impl.taskFor(global.method, groupSize, options, graph);

    // Allocated where floats come back (16 MB at 1024^2, zeroed: its cost shows in a GPU's frame).
    RgbaImage image;
    // Only further lights need a second image (16 MB at 1024^2: its allocation shows beside a
    // GPU's frame time).
    RgbaImage passImage = passCount > 1 ? RgbaImage(settings.width, settings.height) : RgbaImage(0, 0);
    RunReport combined;
    for (size_t light = 0; light < passCount; ++light) {
        const ShadowGeometry &g = geometries[light];
        f.currentPass = light;
        // The passes run one after another and share the output buffer.
        // Fragments (groups) share nothing, so tier one may split them over the executor's
        // devices (issue 7): each device runs a contiguous range of the initial packages with
        // shadow arrays and an output image of its own, merged below by group.
        Event event(*graph, "global illumination frame");
        event.splittable(true);
        std::vector<int> packageFirstGroup;  // per initial package: its first group
        int groupsPerPackage = 1;
        // A part (renderPart) keeps its own units of the sweep and marks every pixel's part.
        std::vector<uint16_t> pixelPart(impl.part ? size_t(settings.width) * settings.height : 0);
        std::vector<size_t> bounds;
        if (global.method == IlluminationMethod::Packages) {
            std::vector<IlluminationPackage> packages;
            for (int group = 0; group < g.groupCount; ++group) {
                const int first = g.firstStep(group);
                if (first >= 0) {
                    packages.push_back({cl_uint(group), cl_uint(first)});
                    packageFirstGroup.push_back(group);
                }
            }
            if (impl.part)
                keepPart(g, *impl.part, settings.width, groupsPerPackage, packages, packageFirstGroup, pixelPart, bounds);
            event.add(task, packages);
        } else {
            std::vector<IlluminationLinePackage> packages;
            const int chunks = (g.groupCount + kSweepChunk - 1) / kSweepChunk;
            for (int chunk = 0; chunk < chunks; ++chunk) {
                packages.push_back({cl_uint(chunk), 0u});
                packageFirstGroup.push_back(chunk * kSweepChunk);
            }
            groupsPerPackage = kSweepChunk;
            if (impl.part)
                keepPart(g, *impl.part, settings.width, groupsPerPackage, packages, packageFirstGroup, pixelPart, bounds);
            event.add(task, packages);
        }
        const size_t packageCount = packageFirstGroup.size();
        event.cost(double(settings.width) * settings.height * g.bins);
        if (settings.deadline) event.deadline(*settings.deadline).keepDropped();
        // A part without units runs nothing: its pass image stays clear.
        const bool runs = packageCount > 0 || !impl.part;
        RunReport run = runs ? impl.executor.run(event) : RunReport();
        const bool cutByDeadline = settings.deadline && run.outcome == RunOutcome::DeadlineExceeded;
        if (runs && run.outcome != RunOutcome::Drained && !cutByDeadline)
            throw std::runtime_error("global illumination: the dispatcher stopped the frame early (" +
                                     run.describeOutcome() + ")");
        if (packageCount > 0 && run.placement.empty())
            throw std::runtime_error("global illumination: the dispatcher's report places no package");
        // The device that ran each group.
        std::vector<size_t> groupDevice(size_t(g.groupCount), run.placement.empty() ? 0 : run.placement.front().device);
        std::vector<size_t> devicesUsed;
        for (const PlacementRecord &placed : run.placement) {
            if (std::find(devicesUsed.begin(), devicesUsed.end(), placed.device) == devicesUsed.end())
                devicesUsed.push_back(placed.device);
            for (size_t i = placed.firstPackage; i < placed.firstPackage + placed.packageCount && i < packageCount; ++i)
                for (int group = packageFirstGroup[i];
                     group < std::min(g.groupCount, packageFirstGroup[i] + groupsPerPackage); ++group)
                    groupDevice[size_t(group)] = placed.device;
        }
        RgbaImage &target = light == 0 ? image : passImage;
        // A frame with a deadline comes back as floats: its unreached pixels are marked on the host.
        const bool encodeHere = impl.encoded.wanted && !impl.part && passCount == 1 && devicesUsed.size() == 1 &&
                                !settings.deadline;
        if (light == 0 && !encodeHere) image = RgbaImage(settings.width, settings.height);
        if (encodeHere) {
            // Converted where it lies; renderEncoded takes impl.encoded, the float image stays empty.
            DeviceContext &device = impl.executor.device(devicesUsed.front());
            impl.encoded.result = impl.encoded.encoder.encode(device, impl.resources.at(&device).output, settings.width,
                                               settings.height, *impl.encoded.wanted);
        } else if (devicesUsed.size() == 1) {
            DeviceContext &device = impl.executor.device(devicesUsed.front());
            device.read(impl.resources.at(&device).output, target.pixels.data(), target.pixels.size() * sizeof(glm::vec4));
        } else if (devicesUsed.size() > 1) {
            std::map<size_t, RgbaImage> parts;
            for (size_t d : devicesUsed) {
                DeviceContext &device = impl.executor.device(d);
                RgbaImage part(settings.width, settings.height);
                device.read(impl.resources.at(&device).output, part.pixels.data(), part.pixels.size() * sizeof(glm::vec4));
                parts.emplace(d, std::move(part));
            }
            // Every pixel belongs to exactly one fragment, hence one group, hence one device.
            for (int fragment = 0; fragment < g.fragmentCount; ++fragment) {
                const RgbaImage &part = parts.at(groupDevice[size_t(fragment / g.fragmentsPerArray)]);
                int x = 0, y = 0;
                for (int step = 0; step < g.majorSize; ++step)
                    if (g.pixel(fragment, step, x, y)) target.at(x, y) = part.at(x, y);
            }
        }
        if (impl.partial) {
            // The caller gathers every part's pixels of each pass before they are summed.
            impl.partial->passes.push_back(target);
            impl.partial->pixelPart.push_back(std::move(pixelPart));
            if (light == 0) impl.partial->unitBounds = bounds;
        } else if (light > 0) {
            addIlluminationPass(image, passImage);
        }
        // A pixel some light's sweep did not reach is unfinished whatever the others gave it
        // (budgeted frames, which run in one process).
        if (cutByDeadline && !impl.partial) markUnreached(image, g, run, global.method);
        if (shadowMap && light == 0) {
            // Each group's final array is the one its last in-image step wrote, on its device.
            shadowMap->fragments = g.groupCount;
            shadowMap->bins = g.storedBins;
            shadowMap->entries.assign(size_t(g.groupCount) * g.storedBins, glm::vec4(0.0f));
            std::map<size_t, std::vector<glm::vec4>> buffers;
            for (size_t d : devicesUsed) {
                DeviceContext &device = impl.executor.device(d);
                std::vector<glm::vec4> both(2 * size_t(g.groupCount) * g.storedBins);
                device.read(impl.resources.at(&device).passes[light].shadow, both.data(), both.size() * sizeof(glm::vec4));
                buffers.emplace(d, std::move(both));
            }
            for (int group = 0; group < g.groupCount && !buffers.empty(); ++group) {
                const int last = g.lastStep(group);
                if (last < 0) continue;
                const std::vector<glm::vec4> &both = buffers.at(groupDevice[size_t(group)]);
                const size_t from = (size_t(last & 1) * g.groupCount + group) * g.storedBins;
                std::copy_n(both.begin() + std::ptrdiff_t(from), g.storedBins,
                            shadowMap->entries.begin() + std::ptrdiff_t(size_t(group) * g.storedBins));
            }
        }
        combined.append(run);  // the lights' passes ran one after another
    }
    if (report) *report = std::move(combined);
    return image;
}

PartialIllumination GlobalIlluminator::renderPart(const RaycastSettings &settings,
                                                 const GlobalIlluminationSettings &global, const IlluminationPart &part,
                                                 RunReport *report) {
    PartialIllumination partial;
    impl_->part = &part;
    impl_->partial = &partial;
    struct Reset {
        Impl &impl;
        ~Reset() { impl.part = nullptr, impl.partial = nullptr; }
    } reset{*impl_};
    render(settings, global, report, nullptr);
    return partial;
}

void addIlluminationPass(RgbaImage &image, const RgbaImage &pass) {
    for (size_t i = 0; i < image.pixels.size(); ++i) image.pixels[i] += glm::vec4(glm::vec3(pass.pixels[i]), 0.0f);
}

EncodedImage GlobalIlluminator::renderEncoded(const RaycastSettings &settings, const GlobalIlluminationSettings &global,
                                              PixelEncoding encoding, RunReport *report, ShadowMapImage *shadowMap) {
    return impl_->encoded.run(encoding, [&] { return render(settings, global, report, shadowMap); },
                              [&](const RgbaImage &image) { return encodeImage(image, encoding); });
}

DeviceImageEncoder &GlobalIlluminator::readbackEncoder() { return impl_->encoded.encoder; }

}  // namespace tierflow
