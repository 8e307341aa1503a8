#include "dispatcher/event.h"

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

}  // namespace tierflow
