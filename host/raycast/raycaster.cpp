#include "host/raycast/raycaster.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <map>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>

#include "dispatcher/build_options.h"
#include "host/core/camera.h"
#include "host/core/device_image.h"
#include "host/io/image_io.h"
#include "host/core/input_error.h"
#include "host/raycast/raycast_setup.h"
#include "host/raycast/scene_arguments.h"
#include "tierflow/cl/common.cl.h"
#include "tierflow/cl/philox.cl.h"
#include "tierflow/cl/raycast.cl.h"

namespace tierflow {

std::string to_string(PackageLayout layout) {
    switch (layout) {
    case PackageLayout::Tiles:
        return "tiles";
    case PackageLayout::Rays:
        return "rays";
    }
    return "unknown";
}


namespace {

using namespace raycast_detail;

// Device layouts in cl/raycast.cl; both are multiples of 16 bytes so float4 members stay aligned
// in the queue arenas.
struct RaycastTilePackage {
    cl_uint tileX, tileY;
    cl_uint ring = 0;  // budgeted frames: the tier-two priority is -ring (raycast_tile_priority)
    cl_uint unused = 0;
};

/// Budgeted frames' priority function, appended to the ray caster's source: the kernel ignores
/// the ring field, the dispatcher runs the innermost ring queued first.
constexpr const char *kTilePrioritySource = R"CL(
int raycast_tile_priority(__global const uchar *record) {
    return -(int)(((__global const uint *)record)[2]);
}
)CL";

/// Square rings of tiles about the focus, four across the image's larger half-extent.
struct TileRings {
    double focusX = 0.0, focusY = 0.0;  // in tiles
    double width = 1.0;                 // tiles per ring

    TileRings(const RaycastSettings &settings) {
        const glm::dvec2 focus = settings.focus.value_or(glm::dvec2(settings.width, settings.height) * 0.5);
        focusX = focus.x / settings.tileSize;
        focusY = focus.y / settings.tileSize;
        const double across = std::ceil(double(settings.width) / settings.tileSize);
        const double down = std::ceil(double(settings.height) / settings.tileSize);
        const double reach = std::max({focusX, across - focusX, focusY, down - focusY});
        width = std::max(1.0, std::ceil(reach / 4.0));
    }
    cl_uint ring(int tx, int ty) const {
        // Chebyshev distance of the tile's centre from the focus.
        const double distance = std::max(std::abs(tx + 0.5 - focusX), std::abs(ty + 0.5 - focusY));
        return cl_uint(std::floor(distance / width));
    }
};
static_assert(sizeof(RaycastTilePackage) == 16);

struct RaycastRayPackage {
    cl_uint pixel;
    cl_uint sample;  // 0: the kernel sets the ray up (box clipping in device arithmetic)
    cl_float tNear, tFar;
    cl_float4 rgba;
};
static_assert(sizeof(RaycastRayPackage) == 32);
static_assert(offsetof(RaycastRayPackage, rgba) == 16);
static_assert(sizeof(glm::vec4) == sizeof(cl_float4), "the output buffer is read straight into RgbaImage");

/// One device's copies of the volume, table and per-frame buffers, kept across renders.
struct DeviceResources : VolumeUploads {
    Buffer output;
};

/// Everything a render passes to the kernels besides the per-device buffers.
struct FrameArguments : SceneArguments {
    float earlyTermination = 1.0f;
    PackageLayout layout = PackageLayout::Tiles;
    cl_uint tileSize = 8, samplesPerPackage = 64;
};

/// Rectangles of the output that one initial package covers, for reading back results of
/// several devices.
struct PixelRange {
    int x0, y0, x1, y1;  // half-open
};

}  // namespace

struct Raycaster::Impl : BakedVolume {
    Executor &executor;

    std::mutex mutex;  // binders of several devices run on several threads at once
    std::map<DeviceContext *, DeviceResources> resources;
    /// One graph per kernel variant (layout and build options): the dispatcher keeps queues and
    /// kernels per graph, so reusing the graph reuses them across frames.
    std::map<std::string, std::unique_ptr<Graph>> graphs;
    FrameArguments frame;  // the render in progress; binders read it
    EncodedReadback encoded;  // renderEncoded's conversion on the device

    Impl(Executor &executor, const Volume &volume, const TransferFunction &transferFunction)
        : BakedVolume(volume, transferFunction), executor(executor) {}

    DeviceResources &resourcesFor(DeviceContext &device) {
        DeviceResources &r = resources[&device];
        r.prepare(device, *this, frame);
        const size_t outputBytes = size_t(frame.width) * frame.height * sizeof(cl_float4);
        if (!r.output || r.output.bytes() != outputBytes)
            r.output = device.createBuffer("raycast image", outputBytes, CL_MEM_WRITE_ONLY);
        return r;
    }

    void bind(DeviceContext &device, KernelArgs &args) {
        std::lock_guard lock(mutex);
        DeviceResources &r = resourcesFor(device);
        const FrameArguments &f = frame;
        addSceneArguments(args, r.output, f, r, table, tableRange, f.earlyTermination);
        args.add(f.layout == PackageLayout::Tiles ? f.tileSize : f.samplesPerPackage);
    }

    /// The rays a work-item of raycast_packets marches, or 1 for raycast_tiles and raycast_rays:
    /// packets need the tiles layout, buffer sampling and 32-bit voxel indices.
    int packetWidth(const RaycastSettings &settings, const FrameArguments &f) const {
        const bool fits = volume.voxelCount() < (size_t(1) << 32);
        return settings.layout == PackageLayout::Tiles && !f.sampleImage && fits ? settings.packetWidth : 1;
    }

    Task taskFor(const RaycastSettings &settings, const BuildOptions &options, int packet, Graph *&graphOut) {
        const bool tiles = settings.layout == PackageLayout::Tiles;
        const bool rings = tiles && settings.deadline.has_value();
        const std::string key = to_string(settings.layout) + "|" + std::to_string(settings.tileSize) + "|" +
                                options.str() + (rings ? "|rings" : "");
        auto &graph = graphs[key];
        if (!graph) {
            graph = std::make_unique<Graph>();
            const std::string source = std::string(cl_source::philox) + "\n" + std::string(cl_source::common) + "\n" +
                                       std::string(cl_source::raycast) + (rings ? kTilePrioritySource : "");
            const char *tileKernel = packet > 1 ? "raycast_packets" : "raycast_tiles";
            Procedure procedure = tiles ? Procedure("raycast_tiles", source, tileKernel, sizeof(RaycastTilePackage))
                                        : Procedure("raycast_rays", source, "raycast_rays", sizeof(RaycastRayPackage));
            const size_t tilePixels = size_t(settings.tileSize) * size_t(settings.tileSize);
            if (tiles)
                procedure.workGroupPerPackage((tilePixels + size_t(packet) - 1) / size_t(packet));
            else
                procedure.workItemPerPackage();
            if (rings) procedure.priorityFunction("raycast_tile_priority");
            procedure.buildOptions(options.str()).bind(
                [this](DeviceContext &device, KernelArgs &args) { bind(device, args); });
            graph->add(std::move(procedure));
        }
        graphOut = graph.get();
        return graph->task(tiles ? "raycast_tiles" : "raycast_rays");
    }
};

Raycaster::Raycaster(Executor &executor, const Volume &volume, const TransferFunction &transferFunction)
    : impl_(std::make_unique<Impl>(executor, volume, transferFunction)) {
    if (volume.voxelCount() == 0 || volume.values.size() != volume.voxelCount())
        throw InputError("raycaster: volume " + volume.source + " has no samples or the wrong number of them");
}

Raycaster::~Raycaster() = default;

void Raycaster::setTransferFunction(const TransferFunction &transferFunction) {
    impl_->setTransferFunction(transferFunction);
}

RgbaImage Raycaster::render(const RaycastSettings &settings, RunReport *report) {
    validate(settings);
    Impl &impl = *impl_;
    const bool earlyTermination = settings.earlyTermination < 1.0;

    FrameArguments &f = impl.frame;
    fillSceneArguments(f, impl, settings,
                       sampleWithImages(impl.executor, impl.volume, impl.volumeHasNaN, settings.sampling));
    f.opacityTable = settings.opacityCorrection == OpacityCorrection::Table;
    f.earlyTermination = float(settings.earlyTermination);
    f.layout = settings.layout;
    f.tileSize = cl_uint(settings.tileSize);
    f.samplesPerPackage = cl_uint(settings.samplesPerPackage);

    Graph *graph = nullptr;
    BuildOptions options = sceneDefines(f, settings, earlyTermination);
    options.define("TF_JITTER", settings.jitter);
    const int packet = impl.packetWidth(settings, f);
    options.define("TF_PACKET", packet);
    const Task task = impl.taskFor(settings, options, packet, graph);

    // Bands of rows, one event each, only when someone watches the progress: every event costs a
    // round trip and a binder call.
    const bool tiles = settings.layout == PackageLayout::Tiles;
    const int tileSize = settings.tileSize;
    const int rowUnit = tiles ? tileSize : 1;  // a band holds whole tile rows
    const int allUnits = (settings.height + rowUnit - 1) / rowUnit;
    const int unitBegin = settings.packageRows ? std::clamp((*settings.packageRows)[0], 0, allUnits) : 0;
    const int unitEnd = settings.packageRows ? std::clamp((*settings.packageRows)[1], unitBegin, allUnits) : allUnits;
    const int units = unitEnd - unitBegin;
    const int bandCount = settings.progress ? std::max(1, std::min(units, 16)) : 1;
    const int tilesAcross = (settings.width + tileSize - 1) / tileSize;

    std::vector<PixelRange> packagePixels;  // per initial package over all bands, for readback
    std::vector<size_t> packageDevice;
    RunReport total;
    for (int band = 0; band < bandCount; ++band) {
        const int firstUnit = unitBegin + units * band / bandCount, endUnit = unitBegin + units * (band + 1) / bandCount;
        const size_t bandStart = packagePixels.size();
        Event event(*graph, "frame");
        event.splittable();
        const bool rings = tiles && settings.deadline.has_value();
        if (rings) event.deadline(*settings.deadline).keepDropped();
        const TileRings ringsAbout(settings);
        if (tiles) {
            std::vector<RaycastTilePackage> packages;
            for (int ty = firstUnit; ty < endUnit; ++ty)
                for (int tx = 0; tx < tilesAcross; ++tx) {
                    packages.push_back({cl_uint(tx), cl_uint(ty), rings ? ringsAbout.ring(tx, ty) : 0u});
                    packagePixels.push_back({tx * tileSize, ty * tileSize, std::min((tx + 1) * tileSize, settings.width),
                                             std::min((ty + 1) * tileSize, settings.height)});
                }
            event.add(task, packages).cost(double(packages.size()) * tileSize * tileSize);
        } else {
            std::vector<RaycastRayPackage> packages;
            packages.reserve(size_t(endUnit - firstUnit) * settings.width);
            for (int y = firstUnit; y < endUnit; ++y)
                for (int x = 0; x < settings.width; ++x) {
                    packages.push_back({cl_uint(size_t(y) * settings.width + x), 0, 0.0f, 0.0f, {}});
                    packagePixels.push_back({x, y, x + 1, y + 1});
                }
            event.add(task, packages).cost(double(packages.size()));
        }
        packageDevice.resize(packagePixels.size(), SIZE_MAX);
        RunReport bandReport = impl.executor.run(event);
        // Without a deadline or cancel only the generation limit stops a run early, and then
        // some pixels were never written; a budgeted frame's deadline leaves unfinishedTiles().
        const bool cutByDeadline = rings && bandReport.outcome == RunOutcome::DeadlineExceeded;
        if (bandReport.outcome != RunOutcome::Drained && !cutByDeadline)
            throw std::runtime_error("raycaster: the dispatcher stopped the frame early (" +
                                     bandReport.describeOutcome() + ")");
        for (const PlacementRecord &placed : bandReport.placement)
            for (size_t i = 0; i < placed.packageCount; ++i)
                packageDevice.at(bandStart + placed.firstPackage + i) = placed.device;
        for (PlacementRecord &placed : bandReport.placement) placed.firstPackage += bandStart;
        total.append(bandReport);
        if (settings.progress) settings.progress(double(band + 1) / double(bandCount));
    }

    RgbaImage image;  // allocated only where floats come back
    std::set<size_t> devicesUsed(packageDevice.begin(), packageDevice.end());
    if (devicesUsed.count(SIZE_MAX))
        throw std::runtime_error("raycaster: the dispatcher's report does not place every package (event '" +
                                 total.event + "', outcome " + total.describeOutcome() + ")");
    const size_t imageBytes = size_t(settings.width) * size_t(settings.height) * sizeof(glm::vec4);
    if (devicesUsed.size() == 1 && impl.encoded.wanted) {
        // Converted where it lies; renderEncoded takes impl.encoded, the float image stays empty.
        DeviceContext &device = impl.executor.device(*devicesUsed.begin());
        impl.encoded.result = impl.encoded.encoder.encode(device, impl.resources.at(&device).output, settings.width, settings.height,
                                           *impl.encoded.wanted);
    } else if (devicesUsed.size() == 1) {
        image = RgbaImage(settings.width, settings.height);
        DeviceContext &device = impl.executor.device(*devicesUsed.begin());
        device.read(impl.resources.at(&device).output, image.pixels.data(), imageBytes);
    } else {
        // Each device wrote only the pixels of its packages: take each package's from its device.
        // Tier one splits into contiguous package ranges, so a device's packages cover a band of
        // rows, and only that band is read back.
        image = RgbaImage(settings.width, settings.height);
        std::vector<glm::vec4> deviceImage(image.pixels.size());
        const size_t rowBytes = size_t(settings.width) * sizeof(glm::vec4);
        for (size_t d : devicesUsed) {
            DeviceContext &device = impl.executor.device(d);
            int firstRow = settings.height, endRow = 0;
            for (size_t i = 0; i < packagePixels.size(); ++i)
                if (packageDevice[i] == d) {
                    firstRow = std::min(firstRow, packagePixels[i].y0);
                    endRow = std::max(endRow, packagePixels[i].y1);
                }
            device.read(impl.resources.at(&device).output, &deviceImage[size_t(firstRow) * settings.width],
                        size_t(endRow - firstRow) * rowBytes, size_t(firstRow) * rowBytes);
            for (size_t i = 0; i < packagePixels.size(); ++i) {
                if (packageDevice[i] != d) continue;
                const PixelRange &r = packagePixels[i];
                for (int y = r.y0; y < r.y1; ++y)
                    std::memcpy(&image.at(r.x0, y), &deviceImage[size_t(y) * settings.width + r.x0],
                                size_t(r.x1 - r.x0) * sizeof(glm::vec4));
            }
        }
    }
    if (report) *report = std::move(total);
    return image;
}

EncodedImage Raycaster::renderEncoded(const RaycastSettings &settings, PixelEncoding encoding, RunReport *report) {
    return impl_->encoded.run(encoding, [&] { return render(settings, report); },
                              [&](const RgbaImage &image) { return encodeImage(image, encoding); });
}

}  // namespace tierflow

namespace tierflow {

int tileRing(const RaycastSettings &settings, int tileX, int tileY) { return int(TileRings(settings).ring(tileX, tileY)); }

std::vector<UnfinishedTile> unfinishedTiles(const RunReport &report, const RaycastSettings &settings) {
    std::vector<UnfinishedTile> tiles;
    for (const ProcedureStatistics &procedure : report.procedures) {
        if (procedure.name != "raycast_tiles") continue;
        const size_t count = procedure.droppedRecords.size() / sizeof(RaycastTilePackage);
        for (size_t i = 0; i < count; ++i) {
            RaycastTilePackage package;
            std::memcpy(&package, procedure.droppedRecords.data() + i * sizeof(package), sizeof(package));
            const int x0 = int(package.tileX) * settings.tileSize, y0 = int(package.tileY) * settings.tileSize;
            tiles.push_back({x0, y0, std::min(x0 + settings.tileSize, settings.width),
                             std::min(y0 + settings.tileSize, settings.height), int(package.ring)});
        }
    }
    return tiles;
}

DeviceImageEncoder &Raycaster::readbackEncoder() { return impl_->encoded.encoder; }

}  // namespace tierflow
