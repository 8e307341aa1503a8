#include "dispatcher/graph.h"

#include "dispatcher/build_options.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <stdexcept>

namespace tierflow {

std::string_view to_string(PackageMapping mapping) {
    return mapping == PackageMapping::WorkItemPerPackage ? "work-item-per-package" : "work-group-per-package";
}

static bool isIdentifier(const std::string &name) {
    if (name.empty() || std::isdigit(static_cast<unsigned char>(name[0]))) return false;
    return std::all_of(name.begin(), name.end(),
                       [](unsigned char c) { return std::isalnum(c) || c == '_'; });
}

Procedure::Procedure(std::string name, std::string source, std::string kernelName, size_t packageBytes)
    : name_(std::move(name)), source_(std::move(source)), kernelName_(std::move(kernelName)),
      packageBytes_(packageBytes) {
    if (!isIdentifier(name_))
        throw std::invalid_argument("procedure name '" + name_ + "' is not a C identifier");
    // Packages move as 32-bit words (deferral, carry-over); see cl/dispatcher_queue.cl.
    if (packageBytes_ == 0 || packageBytes_ % 4 != 0)
        throw std::invalid_argument("procedure '" + name_ + "': package size " + std::to_string(packageBytes_) +
                                    " is not a positive multiple of 4 bytes");
}

Procedure &Procedure::workItemPerPackage(size_t localSize) {
    mapping_ = PackageMapping::WorkItemPerPackage;
    workItems_ = localSize;
    return *this;
}

Procedure &Procedure::workGroupPerPackage(size_t workItems) {
    if (workItems == 0) throw std::invalid_argument("procedure '" + name_ + "': a work-group needs work-items");
    mapping_ = PackageMapping::WorkGroupPerPackage;
    workItems_ = workItems;
    return *this;
}

Procedure &Procedure::buildOptions(std::string options) { options_ = std::move(options); return *this; }
Procedure &Procedure::priority(int priority) { priority_ = priority; return *this; }
Procedure &Procedure::priorityFunction(std::string functionName) {
    if (!isIdentifier(functionName))
        throw std::invalid_argument("procedure '" + name_ + "': priority function '" + functionName +
                                    "' is not a C identifier");
    priorityFunction_ = std::move(functionName);
    return *this;
}
Procedure &Procedure::bind(ArgumentBinder binder) { binder_ = std::move(binder); return *this; }
Procedure &Procedure::initialCapacity(size_t packages) { capacity_ = packages; return *this; }

const std::string &Task::name() const { return graph_->procedure(index_).name(); }

void Task::precedeOne(Task later) {
    if (!graph_ || later.graph_ != graph_) throw std::invalid_argument("tasks of different graphs cannot be linked");
    graph_->precede(*this, later);
}

static uint64_t nextGraphId() {
    static std::atomic<uint64_t> counter{1};
    return counter++;
}

Graph::Graph() : id_(nextGraphId()) {}

Task Graph::add(Procedure procedure) {
    for (const Procedure &have : procedures_)
        if (have.name() == procedure.name())
            throw std::invalid_argument("graph already has a procedure named '" + procedure.name() + "'");
    procedures_.push_back(std::move(procedure));
    predecessors_.emplace_back();
    ancestors_.emplace_back();
    return Task(this, procedures_.size() - 1);
}

Task Graph::task(std::string_view name) {
    for (size_t i = 0; i < procedures_.size(); ++i)
        if (procedures_[i].name() == name) return Task(this, i);
    throw std::invalid_argument("graph has no procedure named '" + std::string(name) + "'");
}

void Graph::precede(Task before, Task after) {
    if (before.index() == after.index())
        throw std::invalid_argument("procedure '" + before.name() + "' cannot precede itself");
    auto &list = predecessors_.at(after.index());
    if (std::find(list.begin(), list.end(), before.index()) == list.end()) list.push_back(before.index());
    updateAncestors();
    const auto &above = ancestors_[before.index()];
    if (std::find(above.begin(), above.end(), after.index()) != above.end()) {
        list.pop_back();
        updateAncestors();
        throw std::invalid_argument("edge " + before.name() + " -> " + after.name() + " would close a cycle");
    }
}

void Graph::updateAncestors() {
    for (size_t node = 0; node < procedures_.size(); ++node) {
        std::vector<bool> seen(procedures_.size(), false);
        std::vector<size_t> stack = predecessors_[node], found;
        while (!stack.empty()) {
            size_t p = stack.back();
            stack.pop_back();
            if (seen[p]) continue;
            seen[p] = true;
            found.push_back(p);
            for (size_t q : predecessors_[p]) stack.push_back(q);
        }
        std::sort(found.begin(), found.end());
        ancestors_[node] = std::move(found);
    }
}

std::string Graph::sharedDefines() const {
    BuildOptions defines;
    defines.define("TF_PROCEDURE_COUNT", procedures_.size());
    for (size_t i = 0; i < procedures_.size(); ++i) defines.define("TF_PROC_" + procedures_[i].name(), i);
    return defines.str();
}

std::string Graph::procedureNames() const {
    std::string names;
    for (const Procedure &procedure : procedures_) names += (names.empty() ? "'" : ", '") + procedure.name() + "'";
    return names.empty() ? "none" : names;
}

}  // namespace tierflow
