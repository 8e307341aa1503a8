#include "dispatcher/run_report.h"

#include <nlohmann/json.hpp>

namespace tierflow {

std::string to_string(RunOutcome outcome) {
    switch (outcome) {
        case RunOutcome::Drained: return "drained";
        case RunOutcome::DeadlineExceeded: return "deadline-exceeded";
        case RunOutcome::Cancelled: return "cancelled";
        case RunOutcome::GenerationLimit: return "generation-limit";
    }
    return "unknown";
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
