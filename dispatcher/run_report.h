#pragma once
// What one event's run did: the statistics record of a run, written as JSON.

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace tierflow {

enum class RunOutcome { Drained, DeadlineExceeded, Cancelled, GenerationLimit, LostWork };
std::string to_string(RunOutcome outcome);

struct ProcedureStatistics {
    std::string name;
    size_t packages = 0;   ///< packages run to completion (deferred ones count once, when they ran)
    size_t launches = 0;   ///< kernel launches
    size_t deferred = 0;   ///< packages that hit a full queue and ran again later
    size_t dropped = 0;    ///< packages still queued when a deadline or cancel stopped the event
    double deviceSeconds = 0.0;
    /// The dropped packages' records (dropped x package size bytes) when the event asked
    /// (Event::keepDropped); Event::addDropped resumes from them. Parts of a run append theirs.
    std::vector<std::byte> droppedRecords{};
};

struct DeviceStatistics {
    size_t device = 0;     ///< executor index
    std::string name;
    size_t generations = 0;
    double deviceSeconds = 0.0;   ///< kernel time from profiling events
    double wallSeconds = 0.0;     ///< host time of the whole run on this device
    double setupSeconds = 0.0;    ///< of which: kernel builds, package upload, argument binding
};

/// A package's reservation failed and it did not defer itself (cl/dispatcher_queue.cl): what it
/// meant to emit is gone, so the run stopped there.
struct LostWork {
    std::string procedure;
    size_t generation = 0;   ///< on the device that saw it
    size_t packages = 0;     ///< packages of `procedure` that failed without deferring
};

/// Which device ran which initial packages (tier one's placement of package batches).
struct PlacementRecord {
    size_t device = 0;
    size_t procedure = 0;
    size_t firstPackage = 0;
    size_t packageCount = 0;
};

struct RunReport {
    std::string event;
    RunOutcome outcome = RunOutcome::Drained;
    size_t generations = 0;       ///< the most any device ran
    size_t queueGrowths = 0;      ///< times a queue overflowed and grew
    double wallSeconds = 0.0;
    double setupSeconds = 0.0;    ///< kernel builds, package upload, argument binding (longest device)
    double deviceSeconds = 0.0;   ///< kernel time summed over devices
    /// Host-side cost of dispatching: time of the generation loop not covered by kernel
    /// execution, per generation (set-up excluded).
    double overheadSecondsPerGeneration = 0.0;
    std::vector<ProcedureStatistics> procedures;
    std::vector<DeviceStatistics> devices;
    std::vector<PlacementRecord> placement;
    std::optional<LostWork> lostWork;   ///< set when outcome is LostWork (the first one seen)
    /// How the generations ran: "generations" (the host's loop) or "resident" (on the device),
    /// "mixed" for parts that ran differently; `executorNote` says why a resident run fell back.
    std::string executorMode = "generations";
    std::string executorNote;

    /// Folds in `part`, a run that followed this one (passes of a frame, bands, chunks): counts
    /// and times add, procedures are matched by name (the same index first) and devices by
    /// executor index, placements are appended, the first outcome other than Drained stays, and
    /// the overhead is the parts' averaged over their generations. Appending to a default
    /// report gives `part`.
    RunReport &append(const RunReport &part);
    /// Parts of one event that ran at the same time on different devices (tier one's split):
    /// the longest part's generations, wall and set-up time, kernel time and counts summed,
    /// devices and placements listed, a later part's outcome other than Drained replaces an
    /// earlier one, and the overhead follows from the devices' loops. One part is returned as is.
    static RunReport combineConcurrent(const std::vector<RunReport> &parts);

    size_t packagesRun() const;
    size_t packagesDropped() const;
    /// One line saying how the run ended ("drained", or what stopped it and, for lost work,
    /// which procedure lost how many packages in which generation).
    std::string describeOutcome() const;
    std::string toJson() const;
};

}  // namespace tierflow
