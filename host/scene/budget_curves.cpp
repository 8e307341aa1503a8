#include "host/scene/budget_curves.h"

#include <unistd.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <sstream>
#include <system_error>

#include "dispatcher/program_cache.h"
#include "host/core/input_error.h"
#include "host/scene/device_tuning.h"

namespace tierflow {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

[[noreturn]] void failIn(const fs::path &file, const std::string &what) {
    throw InputError(file.string() + ": " + what);
}

json levelToJson(const QualityLevel &level) {
    json knobs = json::object();
    const QualityLevel none;
    if (level.imageDivisor != none.imageDivisor) knobs["image_divisor"] = level.imageDivisor;
    if (level.stepFactor != none.stepFactor) knobs["step_factor"] = level.stepFactor;
    if (level.samplesPerBin != none.samplesPerBin) knobs["samples_per_bin"] = level.samplesPerBin;
    if (level.fragmentsPerArray != none.fragmentsPerArray) knobs["fragments_per_array"] = level.fragmentsPerArray;
    if (level.particleFraction != none.particleFraction) knobs["particle_fraction"] = level.particleFraction;
    if (level.repetitions != none.repetitions) knobs["repetitions"] = level.repetitions;
    if (level.subpixelLevel != none.subpixelLevel) knobs["subpixel_level"] = level.subpixelLevel;
    return knobs;
}

json pointsToJson(const std::vector<CurvePoint> &points) {
    json list = json::array();
    for (const CurvePoint &point : points)
        list.push_back({{"level", levelToJson(point.level)}, {"seconds", point.seconds}, {"rmse", point.rmse}});
    return list;
}

/// A number of `object` at `key` within [lo, hi]; `where` names it in messages.
double numberIn(const json &object, const char *key, double lo, double hi, const fs::path &file, const std::string &where) {
    const json &value = object.at(key);
    if (!value.is_number() || !std::isfinite(value.get<double>()) || value.get<double>() < lo || value.get<double>() > hi)
        failIn(file, where + "." + key + ": expected a number in [" + json(lo).dump() + ", " + json(hi).dump() + "]");
    return value.get<double>();
}

QualityLevel levelFromJson(const json &knobs, const fs::path &file, const std::string &where) {
    if (!knobs.is_object()) failIn(file, where + ": expected an object of knobs");
    QualityLevel level;
    for (const auto &item : knobs.items()) {
        // A named copy, not a structured binding: lambdas may not capture those before C++20's
        // P1091 (clang 15 refuses).
        const std::string key = item.key();
        const auto whole = [&](double lo, double hi) {
            const double number = numberIn(knobs, key.c_str(), lo, hi, file, where);
            if (number != std::floor(number)) failIn(file, where + "." + key + ": expected a whole number");
            return int(number);
        };
        if (key == "image_divisor") level.imageDivisor = whole(1, 64);
        else if (key == "step_factor") level.stepFactor = numberIn(knobs, "step_factor", 1e-3, 64.0, file, where);
        else if (key == "samples_per_bin") level.samplesPerBin = whole(0, 8);
        else if (key == "fragments_per_array") level.fragmentsPerArray = whole(0, 4);
        else if (key == "particle_fraction") level.particleFraction = numberIn(knobs, "particle_fraction", 1e-6, 1.0, file, where);
        else if (key == "repetitions") level.repetitions = whole(0, 4096);
        else if (key == "subpixel_level") level.subpixelLevel = whole(0, 64);
        else failIn(file, where + ": unknown knob '" + key + "'");
    }
    return level;
}

json readJson(const fs::path &file) {
    std::ifstream stream(file, std::ios::binary);
    if (!stream) failIn(file, "cannot open budget-curve file");
    try {
        return json::parse(stream);
    } catch (const json::exception &problem) {
        std::string message = problem.what();
        failIn(file, "not valid JSON (" + message.substr(0, message.find('\n')) + ")");
    }
}

/// The curves of one file: its device and (key, points) in file order.
std::pair<std::string, std::vector<std::pair<std::string, std::vector<CurvePoint>>>> parseFile(const fs::path &file) {
    const json root = readJson(file);
    if (!root.is_object()) failIn(file, "expected an object with \"device\" and \"curves\"");
    for (const auto &[key, value] : root.items())
        if (key != "$comment" && key != "device" && key != "curves") failIn(file, "unknown key '" + key + "'");
    if (!root.contains("device") || !root["device"].is_string() || root["device"].get<std::string>().empty())
        failIn(file, "device: expected the device's name");
    if (!root.contains("curves") || !root["curves"].is_array()) failIn(file, "curves: expected an array");
    std::vector<std::pair<std::string, std::vector<CurvePoint>>> curves;
    for (size_t c = 0; c < root["curves"].size(); ++c) {
        const json &curve = root["curves"][c];
        const std::string where = "curves." + std::to_string(c);
        if (!curve.is_object() || !curve.contains("key") || !curve["key"].is_string() || !curve.contains("points") ||
            !curve["points"].is_array() || curve["points"].empty())
            failIn(file, where + ": expected {\"key\": ..., \"points\": [...]} with at least one point");
        for (const auto &[key, value] : curve.items())
            if (key != "key" && key != "points") failIn(file, where + ": unknown key '" + key + "'");
        std::vector<CurvePoint> points;
        for (size_t p = 0; p < curve["points"].size(); ++p) {
            const json &point = curve["points"][p];
            const std::string at = where + ".points." + std::to_string(p);
            if (!point.is_object() || !point.contains("level") || !point.contains("seconds") || !point.contains("rmse"))
                failIn(file, at + ": expected {\"level\": {...}, \"seconds\": s, \"rmse\": e}");
            for (const auto &[key, value] : point.items())
                if (key != "level" && key != "seconds" && key != "rmse") failIn(file, at + ": unknown key '" + key + "'");
            CurvePoint read{levelFromJson(point["level"], file, at + ".level"),
                            numberIn(point, "seconds", 0.0, 3600.0, file, at), numberIn(point, "rmse", 0.0, 1e3, file, at)};
            // The order BudgetedRenderer::render relies on when it picks the last point that fits.
            if (!points.empty() && !(read.seconds >= points.back().seconds && read.rmse < points.back().rmse))
                failIn(file, at + ": points must run by time ascending and error descending");
            points.push_back(read);
        }
        if (!(points.back().level == QualityLevel{}))
            failIn(file, where + ": the last point must be the scene's own level (an empty \"level\")");
        curves.emplace_back(curve["key"].get<std::string>(), std::move(points));
    }
    return {root["device"].get<std::string>(), std::move(curves)};
}

}  // namespace

std::string budgetCurveKey(const Scene &view) {
    const bool mesh = view.mesh.has_value();
    const int width = mesh ? view.pbvr.width : view.raycast.width, height = mesh ? view.pbvr.height : view.raycast.height;
    const char *kind = mesh ? "pbvr" : view.globalIllumination ? "global" : "local";
    char hash[17];
    std::snprintf(hash, sizeof hash, "%016" PRIx64, hashSource(view.contentKey));
    return std::string(kind) + " " + std::to_string(width) + "x" + std::to_string(height) + " " + hash;
}

fs::path BudgetCurveTable::folderFor(const fs::path &tuningLocation) {
    std::error_code error;
    const fs::path folder = fs::is_directory(tuningLocation, error) ? tuningLocation : tuningLocation.parent_path();
    return folder / "budget-curves";
}

void BudgetCurveTable::load(const fs::path &folder) {
    std::error_code error;
    if (!fs::is_directory(folder, error)) return;
    std::vector<fs::path> files;
    for (const fs::directory_entry &entry : fs::directory_iterator(folder, error))
        if (entry.path().extension() == ".json") files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    for (const fs::path &file : files) {
        auto [device, curves] = parseFile(file);
        for (auto &[key, points] : curves) curves_[{device, key}] = Stored{std::move(points), file};
    }
}

const BudgetCurveTable::Stored *BudgetCurveTable::find(const std::string &device, const std::string &key) const {
    const auto found = curves_.find({device, key});
    return found == curves_.end() ? nullptr : &found->second;
}

void BudgetCurveTable::write(const fs::path &file, const std::string &device, const std::string &key,
                             const std::vector<CurvePoint> &points) {
    json root = {{"$comment", "tierflow budget curves (host/scene/budget_curves.h), written by tierflow tune --budget-scene"},
                 {"device", device},
                 {"curves", json::array()}};
    std::error_code error;
    if (fs::exists(file, error)) {
        auto [fileDevice, curves] = parseFile(file);  // a malformed file is an error, not overwritten
        if (fileDevice != device) failIn(file, "holds the curves of '" + fileDevice + "', not of '" + device + "'");
        for (const auto &[oldKey, oldPoints] : curves)
            if (oldKey != key) root["curves"].push_back({{"key", oldKey}, {"points", pointsToJson(oldPoints)}});
    }
    root["curves"].push_back({{"key", key}, {"points", pointsToJson(points)}});
    fs::create_directories(file.parent_path(), error);
    const fs::path temporary = file.string() + ".tmp" + std::to_string(::getpid());
    {
        std::ofstream stream(temporary, std::ios::binary | std::ios::trunc);
        stream << root.dump(2) << "\n";
        if (!stream.flush()) {
            fs::remove(temporary, error);
            failIn(file, "cannot write budget-curve file");
        }
    }
    fs::rename(temporary, file, error);
    if (error) {
        fs::remove(temporary, error);
        failIn(file, "cannot write budget-curve file (" + error.message() + ")");
    }
}

const BudgetCurveTable &budgetCurveTable() {
    static std::once_flag once;
    static BudgetCurveTable table;
    static std::string failure;
    std::call_once(once, [] {
        try {
            if (const std::optional<fs::path> location = tuningTableLocation())
                table.load(BudgetCurveTable::folderFor(*location));
        } catch (const std::exception &problem) {
            failure = problem.what();
        }
    });
    if (!failure.empty()) throw InputError(failure);
    return table;
}

}  // namespace tierflow
