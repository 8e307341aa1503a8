#pragma once
// Procedures and the task graph they form.
//
// A Procedure is an OpenCL kernel that consumes work packages (fixed-size plain records) of
// one type and may emit packages for any procedure of its graph. How packages map to
// work-items is part of the procedure: one work-item per package, or one work-group of N
// work-items per package. A Graph holds procedures as nodes; an edge A -> B says B may start
// only when A has drained, including all the work A's packages emitted.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "dispatcher/cl_handle.h"

namespace tierflow {

class DeviceContext;

enum class PackageMapping { WorkItemPerPackage, WorkGroupPerPackage };
std::string_view to_string(PackageMapping mapping);

/// Sets a procedure's own kernel arguments (those after TF_PROCEDURE_PARAMS) for one device.
/// Called once per event and device that runs the event, before its first launch, on that
/// device's thread: with several devices (a splittable event, or several events at once) the
/// binders of different devices run at the same time. `device.index()` is the executor index.
/// Keep what a binder allocates in a PerDevice (per_device.h), one value per device, not in a
/// variable that each device's binder would overwrite.
using ArgumentBinder = std::function<void(DeviceContext &device, KernelArgs &args)>;

class Procedure {
  public:
    /// `name` must be a C identifier: kernels emit to it as TF_PROC_<name>. `source` is the
    /// OpenCL C holding `kernelName`; `packageBytes` the record size (a multiple of 4). The whole
    /// source is built with the graph's TF_PROC_ names: a source shared by graphs that lack some
    /// of its targets guards those emissions with #ifdef TF_PROC_<target>.
    Procedure(std::string name, std::string source, std::string kernelName, size_t packageBytes);

    /// One work-item per package; `localSize` 0 lets the device choose.
    Procedure &workItemPerPackage(size_t localSize = 0);
    /// One work-group of `workItems` work-items per package.
    Procedure &workGroupPerPackage(size_t workItems);
    /// Extra build options, typically -D feature defines, so each variant compiles only what it uses.
    Procedure &buildOptions(std::string options);
    /// Static priority of all packages of this procedure (tier two; higher runs first).
    Procedure &priority(int priority);
    /// Names a device function `int f(__global const uchar *record)` in `source` that gives each
    /// package's priority; the dispatcher re-evaluates it whenever it orders work.
    Procedure &priorityFunction(std::string functionName);
    Procedure &bind(ArgumentBinder binder);
    /// Queue capacity to start with; queues grow on overflow.
    Procedure &initialCapacity(size_t packages);

    const std::string &name() const { return name_; }
    const std::string &source() const { return source_; }
    const std::string &kernelName() const { return kernelName_; }
    size_t packageBytes() const { return packageBytes_; }
    PackageMapping mapping() const { return mapping_; }
    size_t workItems() const { return workItems_; }
    const std::string &options() const { return options_; }
    int staticPriority() const { return priority_; }
    const std::string &priorityFunctionName() const { return priorityFunction_; }
    const ArgumentBinder &binder() const { return binder_; }
    size_t capacityHint() const { return capacity_; }

  private:
    std::string name_, source_, kernelName_;
    size_t packageBytes_;
    PackageMapping mapping_ = PackageMapping::WorkItemPerPackage;
    size_t workItems_ = 0;
    std::string options_;
    int priority_ = 0;
    std::string priorityFunction_;
    ArgumentBinder binder_;
    size_t capacity_ = 0;
};

class Graph;

/// A cheap handle to a procedure in a graph (the Taskflow pattern).
class Task {
  public:
    Task() = default;
    /// This task's procedure drains before each of `later` may start.
    template <typename... Tasks>
    Task &precede(Tasks... later) {
        (precedeOne(later), ...);
        return *this;
    }
    template <typename... Tasks>
    Task &succeed(Tasks... earlier) {
        (earlier.precedeOne(*this), ...);
        return *this;
    }
    size_t index() const { return index_; }
    const std::string &name() const;
    bool valid() const { return graph_ != nullptr; }
    /// Whether this task was made by `graph.add` (a task indexes its own graph's procedures only).
    bool belongsTo(const Graph &graph) const { return graph_ == &graph; }

  private:
    friend class Graph;
    Task(Graph *graph, size_t index) : graph_(graph), index_(index) {}
    void precedeOne(Task later);
    Graph *graph_ = nullptr;
    size_t index_ = 0;
};

class Graph {
  public:
    Graph();
    Graph(const Graph &) = delete;
    Graph &operator=(const Graph &) = delete;

    Task add(Procedure procedure);
    Task task(std::string_view name);
    void precede(Task before, Task after);

    size_t size() const { return procedures_.size(); }
    const Procedure &procedure(size_t index) const { return procedures_.at(index); }
    const std::vector<size_t> &predecessors(size_t index) const { return predecessors_.at(index); }
    /// Every procedure that must drain before `index` may run (transitive predecessors).
    const std::vector<size_t> &ancestors(size_t index) const { return ancestors_.at(index); }
    /// The -D options every procedure of this graph is built with (TF_PROC_<name>=<index>, ...).
    std::string sharedDefines() const;
    /// The procedures' names for messages: "'a', 'b'" (or "none").
    std::string procedureNames() const;
    /// Unique for the life of the process, to key per-device state.
    uint64_t id() const { return id_; }

  private:
    void updateAncestors();
    std::vector<Procedure> procedures_;
    std::vector<std::vector<size_t>> predecessors_;
    std::vector<std::vector<size_t>> ancestors_;
    uint64_t id_;
};

}  // namespace tierflow
