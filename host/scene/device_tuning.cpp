#include "host/scene/device_tuning.h"

#include <cctype>
#include <cstdlib>
#include <mutex>
#include <system_error>

#include "host/dykstra/dykstra.h"
#include "host/illumination/illumination.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"

namespace tierflow {

namespace fs = std::filesystem;

std::vector<TuningKey> allTuningKeys() {
    using namespace tuning_keys;
    // The settings structs hold the defaults, so a table without entries changes nothing.
    const RaycastSettings raycast;
    const GlobalIlluminationSettings global;
    const PbvrSettings pbvr;
    const DykstraSettings dykstra;
    std::vector<TuningKey> keys = dispatcherTuningKeys();
    keys.push_back({kIlluminationPixelsPerPackage, global.pixelsPerPackage, 1, 16384,
                    "global illumination, packages: pixels a package advances before it re-emits itself"});
    // The kernel needs 1 or a power of two and a multiple of 32 (one reduction lane per warp); the
    // range check here is the coarse one, the renderer rejects the rest.
    keys.push_back({kIlluminationGroupSize, global.groupSize, 1, 1024,
                    "global illumination, packages: work-items per package (power of two, multiple of 32; 1: "
                    "one work-item marches the package's rays, the CPU form)"});
    keys.push_back({kRaycastTileSize, raycast.tileSize, 1, 32, "ray caster, tiles: tile edge in pixels"});
    keys.push_back({kRaycastSamplesPerPackage, raycast.samplesPerPackage, 1, 1 << 20,
                    "ray caster, rays: samples a ray package takes before it re-emits itself"});
    // Which shading gradient is faster depends on the device (memory bandwidth against
    // arithmetic); the images agree to 1e-5, so it is a tuned value, not only a scene key.
    keys.push_back({kRaycastCachedGradients, raycast.gradients == GradientMode::Cached ? 1 : 0, 0, 1,
                    "ray caster and global illumination: 1 reads a gradient cached once per volume, 0 takes "
                    "central differences per sample"});
    // Packets are the CPU's SIMD (PoCL does not vectorise the march across work-items); GPUs run
    // one ray per work-item, so the best width is the device's.
    keys.push_back({kRaycastPacketWidth, raycast.packetWidth, 1, 16,
                    "ray caster, tiles, buffer sampling: rays a work-item marches together as vectors (1, 4, 8, 16)"});
    keys.push_back({kPbvrChunkParticles, int64_t(pbvr.chunkParticles), 1, INT32_MAX,
                    "PBVR, chunks and flat: particles per package / work-item"});
    keys.push_back({kDykstraSweepsPerPackage, dykstra.sweepsPerPackage, 0, 1 << 20,
                    "Dykstra, device methods: sweeps before an unconverged pixel is re-emitted (0: one launch)"});
    return keys;
}

std::string tuningFileNameFor(const std::string &deviceName) {
    std::string slug;
    for (unsigned char c : deviceName) {
        if (std::isalnum(c)) slug += char(std::tolower(c));
        else if (!slug.empty() && slug.back() != '-') slug += '-';
    }
    while (!slug.empty() && slug.back() == '-') slug.pop_back();
    return (slug.empty() ? "device" : slug) + ".json";
}

std::optional<fs::path> tuningTableLocation() {
    std::error_code error;
    if (const char *explicitPath = std::getenv("TIERFLOW_TUNING"); explicitPath && *explicitPath) {
        if (!fs::exists(explicitPath, error))
            throw InputError(std::string(explicitPath) + ": tuning table not found (TIERFLOW_TUNING)");
        return fs::path(explicitPath);
    }
    std::vector<fs::path> candidates;
    if (const char *data = std::getenv("TIERFLOW_DATA"); data && *data) candidates.push_back(fs::path(data) / "tuning");
#ifdef TIERFLOW_INSTALLED_TUNING_DIR
    candidates.push_back(TIERFLOW_INSTALLED_TUNING_DIR);
#endif
#ifdef TIERFLOW_SOURCE_TUNING_DIR
    candidates.push_back(TIERFLOW_SOURCE_TUNING_DIR);
#endif
    for (const fs::path &candidate : candidates)
        if (fs::is_directory(candidate, error)) return candidate;
    return std::nullopt;
}

TuningTable loadTuningTable(const std::optional<fs::path> &location) {
    TuningTable table(allTuningKeys());
    try {
        if (location) table.load(*location);
    } catch (const TuningError &problem) {
        throw InputError(problem.what());
    }
    return table;
}

const TuningTable &deviceTuningTable() {
    // Loaded once; a bad file fails every lookup the same way rather than only the first.
    static std::once_flag once;
    static std::optional<TuningTable> table;
    static std::string failure;
    std::call_once(once, [] {
        try {
            table = loadTuningTable(tuningTableLocation());
        } catch (const std::exception &problem) {
            failure = problem.what();
        }
    });
    if (!table) throw InputError(failure);
    return *table;
}

DeviceTuning tuningFor(const Device &device) { return deviceTuningTable().lookup(device.caps); }

void applyTuning(const DeviceTuning &tuning, RaycastSettings &settings) {
    settings.tileSize = tuning.getInt(tuning_keys::kRaycastTileSize);
    settings.samplesPerPackage = tuning.getInt(tuning_keys::kRaycastSamplesPerPackage);
    settings.gradients =
        tuning.getInt(tuning_keys::kRaycastCachedGradients) != 0 ? GradientMode::Cached : GradientMode::PerSample;
    settings.packetWidth = int(tuning.getInt(tuning_keys::kRaycastPacketWidth));
}

void applyTuning(const DeviceTuning &tuning, GlobalIlluminationSettings &settings) {
    settings.pixelsPerPackage = tuning.getInt(tuning_keys::kIlluminationPixelsPerPackage);
    settings.groupSize = tuning.getInt(tuning_keys::kIlluminationGroupSize);
}

void applyTuning(const DeviceTuning &tuning, PbvrSettings &settings) {
    settings.chunkParticles = uint32_t(tuning.get(tuning_keys::kPbvrChunkParticles));
}

void applyTuning(const DeviceTuning &tuning, DykstraSettings &settings) {
    settings.sweepsPerPackage = tuning.getInt(tuning_keys::kDykstraSweepsPerPackage);
}

void applyTuning(const DeviceTuning &tuning, ExecutorOptions &options) {
    options.pipelineDepth = size_t(tuning.get(tuning_keys::kPipelineDepth));
}

}  // namespace tierflow
