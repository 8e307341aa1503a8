#include "dispatcher/run_report.h"

#include <algorithm>

#include <nlohmann/json.hpp>

namespace tierflow {

std::string to_string(RunOutcome outcome) {
    switch (outcome) {
        case RunOutcome::Drained: return "drained";
        case RunOutcome::DeadlineExceeded: return "deadline-exceeded";
        case RunOutcome::Cancelled: return "cancelled";
        case RunOutcome::GenerationLimit: return "generation-limit";
        case RunOutcome::LostWork: return "lost-work";
    }
    return "unknown";
}

namespace {

void addCounts(ProcedureStatistics &total, const ProcedureStatistics &part) {
    total.packages += part.packages;
    total.launches += part.launches;
    total.deferred += part.deferred;
    total.dropped += part.dropped;
    total.droppedRecords.insert(total.droppedRecords.end(), part.droppedRecords.begin(), part.droppedRecords.end());
    total.deviceSeconds += part.deviceSeconds;
}

/// Parts of one graph list their procedures in the same order; parts of different graphs meet
/// by name.
void mergeProcedures(std::vector<ProcedureStatistics> &total, const std::vector<ProcedureStatistics> &part) {
    for (size_t p = 0; p < part.size(); ++p) {
        if (p < total.size() && total[p].name == part[p].name) {
            addCounts(total[p], part[p]);
            continue;
        }
        auto same = std::find_if(total.begin(), total.end(),
                                 [&](const ProcedureStatistics &t) { return t.name == part[p].name; });
        if (same == total.end())
            total.push_back(part[p]);
        else
            addCounts(*same, part[p]);
    }
}

void mergeDevices(std::vector<DeviceStatistics> &total, const std::vector<DeviceStatistics> &part) {
    for (const DeviceStatistics &device : part) {
        auto same = std::find_if(total.begin(), total.end(),
                                 [&](const DeviceStatistics &d) { return d.device == device.device; });
        if (same == total.end()) {
            total.push_back(device);
            continue;
        }
        same->generations += device.generations;
        same->deviceSeconds += device.deviceSeconds;
        same->wallSeconds += device.wallSeconds;
        same->setupSeconds += device.setupSeconds;
    }
}

/// `fresh`: `total` is a default report, which takes the part's mode.
void combineModes(RunReport &total, const RunReport &part, bool fresh) {
    if (fresh)
        total.executorMode = part.executorMode;
    else if (total.executorMode != part.executorMode)
        total.executorMode = "mixed";
    if (total.executorNote.empty()) total.executorNote = part.executorNote;
}

}  // namespace

RunReport &RunReport::append(const RunReport &part) {
    combineModes(*this, part, event.empty() && generations == 0 && procedures.empty() && devices.empty());
    if (event.empty()) event = part.event;
    if (outcome == RunOutcome::Drained) outcome = part.outcome;
    if (!lostWork) lostWork = part.lostWork;
    if (generations == 0)
        overheadSecondsPerGeneration = part.overheadSecondsPerGeneration;
    else if (part.generations > 0)
        overheadSecondsPerGeneration = (overheadSecondsPerGeneration * double(generations) +
                                        part.overheadSecondsPerGeneration * double(part.generations)) /
                                       double(generations + part.generations);
    generations += part.generations;
    queueGrowths += part.queueGrowths;
    wallSeconds += part.wallSeconds;
    setupSeconds += part.setupSeconds;
    deviceSeconds += part.deviceSeconds;
    mergeProcedures(procedures, part.procedures);
    mergeDevices(devices, part.devices);
    placement.insert(placement.end(), part.placement.begin(), part.placement.end());
    return *this;
}

RunReport RunReport::combineConcurrent(const std::vector<RunReport> &parts) {
    if (parts.empty()) return {};
    RunReport total = parts.front();
    if (parts.size() == 1) return total;
    for (size_t i = 1; i < parts.size(); ++i) {
        const RunReport &part = parts[i];
        total.generations = std::max(total.generations, part.generations);
        total.queueGrowths += part.queueGrowths;
        total.wallSeconds = std::max(total.wallSeconds, part.wallSeconds);
        total.setupSeconds = std::max(total.setupSeconds, part.setupSeconds);
        total.deviceSeconds += part.deviceSeconds;
        if (part.outcome != RunOutcome::Drained) total.outcome = part.outcome;
        if (!total.lostWork) total.lostWork = part.lostWork;
        combineModes(total, part, false);
        mergeProcedures(total.procedures, part.procedures);
        mergeDevices(total.devices, part.devices);
        total.placement.insert(total.placement.end(), part.placement.begin(), part.placement.end());
    }
    // Each device's loop time not covered by its kernels, over all generations run.
    double overhead = 0.0;
    size_t generations = 0;
    for (const DeviceStatistics &device : total.devices) {
        overhead += std::max(0.0, device.wallSeconds - device.setupSeconds - device.deviceSeconds);
        generations += device.generations;
    }
    total.overheadSecondsPerGeneration = generations ? overhead / double(generations) : 0.0;
    return total;
}

size_t RunReport::packagesRun() const {
    size_t total = 0;
    for (const auto &procedure : procedures) total += procedure.packages;
    return total;
}

size_t RunReport::packagesDropped() const {
    size_t total = 0;
    for (const auto &procedure : procedures) total += procedure.dropped;
    return total;
}

std::string RunReport::describeOutcome() const {
    if (outcome == RunOutcome::LostWork && lostWork)
        return "lost-work: " + std::to_string(lostWork->packages) + " package(s) of procedure '" +
               lostWork->procedure + "' failed a reservation without tf_defer in generation " +
               std::to_string(lostWork->generation);
    return to_string(outcome);
}

std::string RunReport::toJson() const {
    nlohmann::json json;
    json["event"] = event;
    json["outcome"] = to_string(outcome);
    json["generations"] = generations;
    json["queue_growths"] = queueGrowths;
    json["wall_seconds"] = wallSeconds;
    json["setup_seconds"] = setupSeconds;
    json["device_seconds"] = deviceSeconds;
    json["overhead_seconds_per_generation"] = overheadSecondsPerGeneration;
    json["packages_run"] = packagesRun();
    json["packages_dropped"] = packagesDropped();
    json["executor_mode"] = executorMode;
    if (!executorNote.empty()) json["executor_note"] = executorNote;
    if (lostWork)
        json["lost_work"] = {{"procedure", lostWork->procedure}, {"generation", lostWork->generation},
                             {"packages", lostWork->packages}};
    for (const auto &p : procedures)
        json["procedures"].push_back({{"name", p.name}, {"packages", p.packages}, {"launches", p.launches},
                                      {"deferred", p.deferred}, {"dropped", p.dropped},
                                      {"device_seconds", p.deviceSeconds}});
    for (const auto &d : devices)
        json["devices"].push_back({{"device", d.device}, {"name", d.name}, {"generations", d.generations},
                                   {"device_seconds", d.deviceSeconds}, {"wall_seconds", d.wallSeconds},
                                   {"setup_seconds", d.setupSeconds}});
    for (const auto &p : placement)
        json["placement"].push_back({{"device", p.device}, {"procedure", p.procedure},
                                     {"first_package", p.firstPackage}, {"package_count", p.packageCount}});
    return json.dump(2);
}

}  // namespace tierflow
