#pragma once
// The algorithms' tuning keys, registered with their built-in defaults beside the dispatcher's,
// and the table every run reads (dispatcher/tuning_table.h has the file format and lookup order).
//
// The table is found, first match wins: the TIERFLOW_TUNING environment variable (a file or a
// folder of *.json), $TIERFLOW_DATA/tuning, the installed share/tierflow/tuning, the source
// tree's data/tuning. None of them: the built-in defaults.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "dispatcher/executor.h"
#include "dispatcher/tuning_table.h"

namespace tierflow {

struct RaycastSettings;
struct GlobalIlluminationSettings;
struct PbvrSettings;
struct DykstraSettings;

namespace tuning_keys {
inline constexpr const char *kIlluminationPixelsPerPackage = "illumination.pixels_per_package";
inline constexpr const char *kIlluminationGroupSize = "illumination.group_size";
inline constexpr const char *kRaycastTileSize = "raycast.tile_size";
inline constexpr const char *kRaycastSamplesPerPackage = "raycast.samples_per_package";
inline constexpr const char *kRaycastCachedGradients = "raycast.cached_gradients";
inline constexpr const char *kRaycastPacketWidth = "raycast.packet_width";
inline constexpr const char *kPbvrChunkParticles = "pbvr.chunk_particles";
inline constexpr const char *kDykstraSweepsPerPackage = "dykstra.sweeps_per_package";
}  // namespace tuning_keys

/// The dispatcher's keys and the algorithms', defaults equal to the settings structs' defaults.
std::vector<TuningKey> allTuningKeys();

/// Where the table is read from (see above); nullopt when none exists. InputError when
/// TIERFLOW_TUNING names something that does not exist.
std::optional<std::filesystem::path> tuningTableLocation();

/// The file name of a device's own table entries: "nvidia-h100-80gb-hbm3.json" for
/// "NVIDIA H100 80GB HBM3" (tierflow tune's table, the budget curves).
std::string tuningFileNameFor(const std::string &deviceName);

/// Reads a table (file or folder) with all keys registered; InputError naming the file.
TuningTable loadTuningTable(const std::optional<std::filesystem::path> &location);

/// The process-wide table, read on first use from tuningTableLocation().
const TuningTable &deviceTuningTable();

/// The values for a device from the process-wide table.
DeviceTuning tuningFor(const Device &device);

/// Copy the tuned values into the settings; callers keep what a scene or option set explicitly
/// by applying these before their own overrides.
void applyTuning(const DeviceTuning &tuning, RaycastSettings &settings);
void applyTuning(const DeviceTuning &tuning, GlobalIlluminationSettings &settings);
void applyTuning(const DeviceTuning &tuning, PbvrSettings &settings);
void applyTuning(const DeviceTuning &tuning, DykstraSettings &settings);
void applyTuning(const DeviceTuning &tuning, ExecutorOptions &options);

}  // namespace tierflow
