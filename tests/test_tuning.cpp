// Per-device tuning tables (dispatcher/tuning_table.h, host/scene/device_tuning.h): the lookup order
// device name > most specific pattern > default entry > built-in, per key; the shipped table;
// one-line errors naming the file for bad JSON, unknown keys and out-of-range values; and the
// entry `tierflow tune` writes.

#include <doctest/doctest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "host/scene/device_tuning.h"
#include "host/scene/renderer_choice.h"
#include "host/dykstra/dykstra.h"
#include "host/illumination/illumination.h"
#include "host/core/input_error.h"
#include "host/pbvr/pbvr.h"
#include "host/raycast/raycaster.h"

using namespace tierflow;
namespace fs = std::filesystem;

namespace {

fs::path scratch(const std::string &name) {
    fs::path folder = fs::temp_directory_path() / "tierflow_test_tuning";
    fs::create_directories(folder);
    return folder / name;
}

fs::path writeFile(const std::string &name, const std::string &text) {
    fs::path file = scratch(name);
    std::ofstream(file, std::ios::binary | std::ios::trunc) << text;
    return file;
}

DeviceCapabilities fakeDevice(std::string name, std::string vendor, DeviceType type) {
    DeviceCapabilities caps;
    caps.name = std::move(name);
    caps.vendor = std::move(vendor);
    caps.platformName = "Test Platform";
    caps.type = type;
    return caps;
}

/// The message of what `action` throws as E; fails the test when nothing is thrown.
template <typename E, typename F>
std::string errorOf(F &&action) {
    try {
        action();
    } catch (const E &error) {
        return error.what();
    }
    FAIL("no error thrown");
    return {};
}

const char *kLayeredTable = R"({
  "entries": [
    {"default": true, "values": {"raycast.tile_size": 4, "pbvr.chunk_particles": 100}},
    {"match": {"type": "gpu"}, "values": {"raycast.tile_size": 16, "dispatcher.pipeline_depth": 2}},
    {"match": {"type": "gpu", "vendor": "nvidia"}, "values": {"raycast.tile_size": 32}},
    {"device": "NVIDIA H100 80GB HBM3", "values": {"illumination.pixels_per_package": 24}}
  ]})";

}  // namespace

TEST_CASE("lookup goes device name, then the most specific pattern, then default, then built-in, per key" *
          doctest::timeout(10)) {
    TuningTable table(allTuningKeys());
    table.loadFile(writeFile("layered.json", kLayeredTable));
    const GlobalIlluminationSettings builtIn;

    DeviceTuning h100 = table.lookup(fakeDevice("NVIDIA H100 80GB HBM3", "NVIDIA Corporation", DeviceType::Gpu));
    CHECK(h100.get(tuning_keys::kIlluminationPixelsPerPackage) == 24);
    CHECK(h100.source(tuning_keys::kIlluminationPixelsPerPackage) == TuningSource::DeviceEntry);
    CHECK(h100.get(tuning_keys::kRaycastTileSize) == 32);  // two-condition pattern beats one
    CHECK(h100.source(tuning_keys::kRaycastTileSize) == TuningSource::PatternEntry);
    CHECK(h100.get(tuning_keys::kPipelineDepth) == 2);
    CHECK(h100.get(tuning_keys::kPbvrChunkParticles) == 100);
    CHECK(h100.source(tuning_keys::kPbvrChunkParticles) == TuningSource::DefaultEntry);
    CHECK(h100.get(tuning_keys::kIlluminationGroupSize) == builtIn.groupSize);
    CHECK(h100.source(tuning_keys::kIlluminationGroupSize) == TuningSource::BuiltIn);

    // Another NVIDIA GPU: no device entry, so the built-in pixels per package.
    DeviceTuning h200 = table.lookup(fakeDevice("NVIDIA H200", "NVIDIA Corporation", DeviceType::Gpu));
    CHECK(h200.get(tuning_keys::kIlluminationPixelsPerPackage) == builtIn.pixelsPerPackage);
    CHECK(h200.get(tuning_keys::kRaycastTileSize) == 32);

    DeviceTuning otherGpu = table.lookup(fakeDevice("Radeon", "AMD", DeviceType::Gpu));
    CHECK(otherGpu.get(tuning_keys::kRaycastTileSize) == 16);

    DeviceTuning cpu = table.lookup(fakeDevice("cpu-haswell", "GenuineIntel", DeviceType::Cpu));
    CHECK(cpu.get(tuning_keys::kRaycastTileSize) == 4);
    CHECK(cpu.get(tuning_keys::kPipelineDepth) == ExecutorOptions{}.pipelineDepth);

    // Device names match exactly, not as substrings.
    DeviceTuning lookalike = table.lookup(fakeDevice("NVIDIA H100 80GB HBM3 MIG 1g", "NVIDIA", DeviceType::Gpu));
    CHECK(lookalike.get(tuning_keys::kIlluminationPixelsPerPackage) == builtIn.pixelsPerPackage);
}

TEST_CASE("built-in defaults are the settings' defaults, and the shipped default entry repeats them" *
          doctest::timeout(10)) {
    TuningTable empty(allTuningKeys());
    DeviceTuning tuning = empty.lookup(fakeDevice("anything", "anyone", DeviceType::Other));
    RaycastSettings raycast;
    GlobalIlluminationSettings global;
    PbvrSettings pbvr;
    DykstraSettings dykstra;
    ExecutorOptions executor;
    // Settings changed by a table must come back to these values when the table is the default.
    raycast.tileSize = raycast.samplesPerPackage = 1;
    raycast.gradients = GradientMode::Cached;
    global.pixelsPerPackage = global.groupSize = 1;
    pbvr.chunkParticles = 1;
    dykstra.sweepsPerPackage = 1;
    executor.pipelineDepth = 1;
    applyTuning(tuning, raycast);
    applyTuning(tuning, global);
    applyTuning(tuning, pbvr);
    applyTuning(tuning, dykstra);
    applyTuning(tuning, executor);
    CHECK(raycast.tileSize == RaycastSettings{}.tileSize);
    CHECK(raycast.samplesPerPackage == RaycastSettings{}.samplesPerPackage);
    CHECK(raycast.gradients == RaycastSettings{}.gradients);
    CHECK(global.pixelsPerPackage == GlobalIlluminationSettings{}.pixelsPerPackage);
    CHECK(global.groupSize == GlobalIlluminationSettings{}.groupSize);
    CHECK(pbvr.chunkParticles == PbvrSettings{}.chunkParticles);
    CHECK(dykstra.sweepsPerPackage == DykstraSettings{}.sweepsPerPackage);
    CHECK(executor.pipelineDepth == ExecutorOptions{}.pipelineDepth);

    const char *data = std::getenv("TIERFLOW_DATA");
    REQUIRE(data != nullptr);
    TuningTable shipped = loadTuningTable(fs::path(data) / "tuning" / "default.json");
    DeviceTuning fromFile = shipped.lookup(fakeDevice("anything", "anyone", DeviceType::Other));
    for (const TuningKey &key : allTuningKeys()) {
        CAPTURE(key.name);
        CHECK(fromFile.source(key.name) == TuningSource::DefaultEntry);
        CHECK(fromFile.get(key.name) == key.defaultValue);
    }
}

TEST_CASE("a folder loads its files in name order, later ones overriding at the same level" *
          doctest::timeout(10)) {
    fs::path folder = scratch("folder");
    fs::remove_all(folder);
    fs::create_directories(folder);
    std::ofstream(folder / "a.json") << R"({"entries": [{"default": true, "values": {"raycast.tile_size": 4}}]})";
    std::ofstream(folder / "b.json") << R"({"entries": [{"default": true, "values": {"raycast.tile_size": 12}}]})";
    std::ofstream(folder / "notes.txt") << "not a table";
    TuningTable table = loadTuningTable(folder);
    CHECK(table.entries().size() == 2);
    CHECK(table.lookup(fakeDevice("x", "y", DeviceType::Cpu)).get(tuning_keys::kRaycastTileSize) == 12);
}

TEST_CASE("bad tables are a one-line error naming the file" * doctest::timeout(10)) {
    struct Case {
        const char *name, *text, *expected;
    };
    const Case cases[] = {
        {"truncated.json", R"({"entries": [{"default": true)", "invalid JSON"},
        {"unknown_key.json", R"({"entries": [{"default": true, "values": {"raycast.tile_sise": 8}}]})",
         "unknown tuning key 'raycast.tile_sise'"},
        {"out_of_range.json", R"({"entries": [{"default": true, "values": {"raycast.tile_size": 64}}]})",
         "raycast.tile_size = 64 is outside [1, 32]"},
        {"not_integer.json", R"({"entries": [{"default": true, "values": {"raycast.tile_size": 8.5}}]})",
         "must be an integer"},
        {"no_selector.json", R"({"entries": [{"values": {"raycast.tile_size": 8}}]})", "needs exactly one of"},
        {"two_selectors.json", R"({"entries": [{"default": true, "device": "x", "values": {}}]})",
         "needs exactly one of"},
        {"bad_type.json", R"({"entries": [{"match": {"type": "fpga"}, "values": {}}]})", "match.type"},
        {"top_level.json", R"({"entries": [], "entry": []})", "unknown key 'entry'"},
        {"no_entries.json", R"([1, 2])", "expected an object"},
        // Issue 14, the 10-minute fuzz run: a number beyond a double's range is nlohmann's
        // out_of_range, not a parse error, and ended the program.
        {"overflow.json", R"({"entries": [], "$comment": 8888888888888888888888888888888e886})", "invalid JSON"},
    };
    for (const Case &bad : cases) {
        CAPTURE(bad.name);
        fs::path file = writeFile(bad.name, bad.text);
        std::string message = errorOf<InputError>([&] { loadTuningTable(file); });
        CHECK(message.rfind(file.string() + ":", 0) == 0);
        CHECK(message.find(bad.expected) != std::string::npos);
        CHECK(message.find('\n') == std::string::npos);
    }
    // A bad file adds nothing, not even its valid entries.
    TuningTable table(allTuningKeys());
    fs::path mixed = writeFile("mixed.json", R"({"entries": [{"default": true, "values": {"raycast.tile_size": 4}},
                                                        {"default": true, "values": {"nope": 1}}]})");
    CHECK_THROWS_AS(table.loadFile(mixed), TuningError);
    CHECK(table.entries().empty());
    std::string missing = errorOf<InputError>([&] { loadTuningTable(scratch("absent.json")); });
    CHECK(missing.find("absent.json: tuning table not found") != std::string::npos);
}

TEST_CASE("writing a device entry merges into it and keeps the file's other entries" * doctest::timeout(10)) {
    fs::path file = scratch("written.json");
    fs::remove(file);
    TuningTable writer(allTuningKeys());
    writer.writeDeviceEntry(file, "Device A", {{tuning_keys::kRaycastTileSize, 16}});
    writer.writeDeviceEntry(file, "Device B", {{tuning_keys::kRaycastTileSize, 2}});
    writer.writeDeviceEntry(file, "Device A", {{tuning_keys::kPbvrChunkParticles, 1024}});

    TuningTable table = loadTuningTable(file);
    CHECK(table.entries().size() == 2);
    DeviceTuning a = table.lookup(fakeDevice("Device A", "v", DeviceType::Gpu));
    CHECK(a.get(tuning_keys::kRaycastTileSize) == 16);
    CHECK(a.get(tuning_keys::kPbvrChunkParticles) == 1024);
    CHECK(table.lookup(fakeDevice("Device B", "v", DeviceType::Gpu)).get(tuning_keys::kRaycastTileSize) == 2);

    CHECK_THROWS_AS(writer.writeDeviceEntry(file, "Device C", {{"no.such.key", 1}}), TuningError);
    CHECK(loadTuningTable(file).entries().size() == 2);  // the failed write left the file as it was
}

TEST_CASE("the table is found through TIERFLOW_TUNING, else TIERFLOW_DATA, and read for the device in use" *
          doctest::timeout(30)) {
    // Restores the environment whatever happens, as other cases of this binary read it.
    struct Environment {
        std::string tuning, data;
        bool hadTuning, hadData;
        Environment() {
            const char *t = std::getenv("TIERFLOW_TUNING"), *d = std::getenv("TIERFLOW_DATA");
            hadTuning = t != nullptr, hadData = d != nullptr;
            tuning = t ? t : "", data = d ? d : "";
        }
        ~Environment() {
            hadTuning ? setenv("TIERFLOW_TUNING", tuning.c_str(), 1) : unsetenv("TIERFLOW_TUNING");
            hadData ? setenv("TIERFLOW_DATA", data.c_str(), 1) : unsetenv("TIERFLOW_DATA");
        }
    } restore;

    fs::path dataFolder = scratch("data");
    fs::remove_all(dataFolder);
    fs::create_directories(dataFolder / "tuning");
    unsetenv("TIERFLOW_TUNING");
    setenv("TIERFLOW_DATA", dataFolder.c_str(), 1);
    REQUIRE(tuningTableLocation().has_value());
    CHECK(*tuningTableLocation() == dataFolder / "tuning");

    setenv("TIERFLOW_TUNING", scratch("nowhere.json").c_str(), 1);
    std::string missing = errorOf<InputError>([] { tuningTableLocation(); });
    CHECK(missing.find("nowhere.json: tuning table not found (TIERFLOW_TUNING)") != std::string::npos);

    // The process-wide table, read once on first use, gives this device its own entry.
    const Device device = selectDevices("").front();
    fs::path table = writeFile("this_device.json", R"({"entries": [{"device": ")" + device.caps.name +
                                                         R"(", "values": {"raycast.tile_size": 5}}]})");
    setenv("TIERFLOW_TUNING", table.c_str(), 1);
    DeviceTuning tuning = tuningFor(device);
    CHECK(tuning.device == device.caps.name);
    CHECK(tuning.get(tuning_keys::kRaycastTileSize) == 5);
    CHECK(tuning.source(tuning_keys::kRaycastTileSize) == TuningSource::DeviceEntry);
    CHECK(tuning.source(tuning_keys::kPipelineDepth) == TuningSource::BuiltIn);
}

TEST_CASE("the renderer chooser: scene key, else tuned value, else default, for every tuned key" *
          doctest::timeout(10)) {
    const fs::path file = writeFile("chooser.json", R"({"entries": [{"default": true, "values": {
        "raycast.tile_size": 4, "raycast.samples_per_package": 99, "raycast.cached_gradients": 1,
        "illumination.pixels_per_package": 24,
        "illumination.group_size": 128, "pbvr.chunk_particles": 100, "dykstra.sweeps_per_package": 7}}]})");
    const DeviceTuning tuning = loadTuningTable(file).lookup(fakeDevice("x", "y", DeviceType::Cpu));
    const std::string volumeScene = R"({"volume": "/v.vti", "transfer_function": "/tf.json")";

    const RendererChoice tuned = chooseRenderer(parseScene(volumeScene + "}", "/s.json"), tuning);
    CHECK(tuned.kind == RendererKind::RayCasting);
    CHECK(tuned.raycast.tileSize == 4);
    CHECK(tuned.raycast.samplesPerPackage == 99);
    CHECK(tuned.raycast.gradients == GradientMode::Cached);
    CHECK(tuned.global.pixelsPerPackage == 24);
    CHECK(tuned.global.groupSize == 128);

    const RendererChoice given = chooseRenderer(
        parseScene(volumeScene + R"(, "illumination": "global", "tile_size": 8, "pixels_per_package": 8,
                                     "gradients": "per_sample"})",
                   "/s.json"),
        tuning);
    CHECK(given.kind == RendererKind::GlobalIllumination);
    CHECK(given.raycast.tileSize == 8);
    CHECK(given.global.pixelsPerPackage == 8);
    CHECK(given.raycast.gradients == GradientMode::PerSample);

    const std::string meshScene = R"({"mesh": {"procedural": "box"}, "transfer_function": "/tf.json")";
    const RendererChoice mesh = chooseRenderer(parseScene(meshScene + "}", "/s.json"), tuning);
    CHECK(mesh.kind == RendererKind::Pbvr);
    CHECK(mesh.pbvr.chunkParticles == 100);
    CHECK(chooseRenderer(parseScene(meshScene + R"(, "pbvr": {"chunk_size": 5}})", "/s.json"), tuning)
              .pbvr.chunkParticles == 5);

    DykstraSettings dykstra;
    applyDykstraTuning(tuning, dykstra, std::nullopt);
    CHECK(dykstra.sweepsPerPackage == 7);
    applyDykstraTuning(tuning, dykstra, 3);
    CHECK(dykstra.sweepsPerPackage == 3);
}
