#include "dispatcher/event.h"

namespace tierflow {

Event &Event::addBytes(Task procedure, const void *records, size_t count, size_t recordBytes) {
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
