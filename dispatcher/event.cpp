#include "dispatcher/event.h"

#include "dispatcher/run_report.h"

namespace tierflow {

Event &Event::addBytes(Task procedure, const void *records, size_t count, size_t recordBytes) {
    // Issue 13: a default Task{} or another graph's task indexed this graph's procedures silently.
    if (!procedure.valid())
        throw std::invalid_argument("event '" + name_ + "': packages for an empty Task (not made by Graph::add)");
    if (!procedure.belongsTo(*graph_))
        throw std::invalid_argument("event '" + name_ + "': task '" + procedure.name() +
                                    "' belongs to another graph than the event's (whose procedures are " +
                                    graph_->procedureNames() + ")");
    const Procedure &target = graph_->procedure(procedure.index());
    if (recordBytes != target.packageBytes())
        throw std::invalid_argument("event '" + name_ + "': packages of " + std::to_string(recordBytes) +
                                    " bytes for procedure '" + target.name() + "', which takes " +
                                    std::to_string(target.packageBytes()));
    if (count == 0) return *this;
    InitialPackages packages{procedure.index(), std::vector<std::byte>(count * recordBytes), count};
    std::memcpy(packages.records.data(), records, count * recordBytes);
    initial_.push_back(std::move(packages));
    return *this;
}

Event &Event::addDropped(const RunReport &stopped) {
    for (const ProcedureStatistics &statistics : stopped.procedures) {
        if (statistics.dropped == 0) continue;
        size_t index = graph_->size();
        for (size_t p = 0; p < graph_->size(); ++p)
            if (graph_->procedure(p).name() == statistics.name) index = p;
        if (index == graph_->size())
            throw std::invalid_argument("event '" + name_ + "': event '" + stopped.event +
                                        "' dropped packages of procedure '" + statistics.name +
                                        "', which this event's graph lacks (its procedures are " +
                                        graph_->procedureNames() + ")");
        const size_t bytes = graph_->procedure(index).packageBytes();
        if (statistics.droppedRecords.size() != statistics.dropped * bytes)
            throw std::invalid_argument("event '" + name_ + "': event '" + stopped.event + "' dropped " +
                                        std::to_string(statistics.dropped) + " packages of procedure '" +
                                        statistics.name + "' but its report holds " +
                                        std::to_string(statistics.droppedRecords.size()) + " bytes of them, not " +
                                        std::to_string(statistics.dropped * bytes) +
                                        " (the stopped event needs keepDropped())");
        initial_.push_back({index, statistics.droppedRecords, statistics.dropped});
    }
    return *this;
}

}  // namespace tierflow
