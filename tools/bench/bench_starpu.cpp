// StarPU against tierflow's dispatcher on one OpenCL device, the workloads a user choosing a
// task runtime would compare: N tiny independent tasks, and a fan-out tree whose tasks submit
// their children. Each StarPU task runs one OpenCL kernel of one work-item that bumps a counter
// (the same body as tierflow's packages), the counter checked afterwards. StarPU runs with one
// OpenCL worker on the chosen device and no CPU workers, the eager scheduler (the least
// scheduling work per task), and synchronous codelets (clFinish per task, StarPU's documented
// OpenCL codelet form).

#include "tools/bench/bench_starpu.h"

#include <starpu.h>
#include <starpu_opencl.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "tools/bench/bench_dispatcher.h"

namespace tierflow::bench {

namespace {

using Clock = std::chrono::steady_clock;

const char *kTinyKernel = "__kernel void tiny(__global uint *done) { atomic_inc(done); }\n";

struct StarpuState {
    starpu_opencl_program program{};
    cl_mem counter = nullptr;  ///< on the one OpenCL worker's device, created on first use
    int devid = -1;
};
StarpuState state;

struct FanOutArgument {
    unsigned depth;
    unsigned fanOut;
};

void runTinyKernel() {
    cl_kernel kernel;
    cl_command_queue queue;
    const int devid = starpu_worker_get_devid(starpu_worker_get_id());
    if (starpu_opencl_load_kernel(&kernel, &queue, &state.program, "tiny", devid) != CL_SUCCESS)
        STARPU_ABORT();
    if (!state.counter) {
        cl_context context;
        starpu_opencl_get_context(devid, &context);
        cl_int error = CL_SUCCESS;
        cl_uint zero = 0;
        state.counter = clCreateBuffer(context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, sizeof zero, &zero, &error);
        if (error != CL_SUCCESS) STARPU_OPENCL_REPORT_ERROR(error);
        state.devid = devid;
    }
    clSetKernelArg(kernel, 0, sizeof(cl_mem), &state.counter);
    size_t global = 1, local = 1;
    cl_event event;
    cl_int error = clEnqueueNDRangeKernel(queue, kernel, 1, nullptr, &global, &local, 0, nullptr, &event);
    if (error != CL_SUCCESS) STARPU_OPENCL_REPORT_ERROR(error);
    clFinish(queue);
    starpu_opencl_collect_stats(event);
    clReleaseEvent(event);
    starpu_opencl_release_kernel(kernel);
}

void tinyTask(void **, void *) { runTinyKernel(); }

starpu_codelet tinyCodelet = [] {
    starpu_codelet codelet;
    starpu_codelet_init(&codelet);
    codelet.where = STARPU_OPENCL;
    codelet.opencl_funcs[0] = tinyTask;
    codelet.nbuffers = 0;
    codelet.name = "tiny";
    return codelet;
}();

void fanOutTask(void **, void *argument);
starpu_codelet fanOutCodelet = [] {
    starpu_codelet codelet;
    starpu_codelet_init(&codelet);
    codelet.where = STARPU_OPENCL;
    codelet.opencl_funcs[0] = fanOutTask;
    codelet.nbuffers = 0;
    codelet.name = "fan-out";
    return codelet;
}();

/// Runs its kernel, then submits its children from inside the task (StarPU allows submission
/// from a codelet as long as it does not wait).
void fanOutTask(void **, void *argument) {
    const FanOutArgument parent = *static_cast<const FanOutArgument *>(argument);
    runTinyKernel();
    if (parent.depth == 0) return;
    for (unsigned c = 0; c < parent.fanOut; ++c) {
        starpu_task *child = starpu_task_create();
        child->cl = &fanOutCodelet;
        auto *childArgument = static_cast<FanOutArgument *>(std::malloc(sizeof(FanOutArgument)));
        *childArgument = {parent.depth - 1, parent.fanOut};
        child->cl_arg = childArgument;
        child->cl_arg_size = sizeof(FanOutArgument);
        child->cl_arg_free = 1;
        if (starpu_task_submit(child) != 0) STARPU_ABORT();
    }
}

cl_uint readAndResetCounter() {
    cl_command_queue queue;
    starpu_opencl_get_queue(state.devid, &queue);
    cl_uint count = 0, zero = 0;
    clEnqueueReadBuffer(queue, state.counter, CL_TRUE, 0, sizeof count, &count, 0, nullptr, nullptr);
    clEnqueueWriteBuffer(queue, state.counter, CL_TRUE, 0, sizeof zero, &zero, 0, nullptr, nullptr);
    return count;
}

double starpuIndependent(size_t tasks) {
    Clock::time_point start = Clock::now();
    for (size_t t = 0; t < tasks; ++t) {
        starpu_task *task = starpu_task_create();
        task->cl = &tinyCodelet;
        if (starpu_task_submit(task) != 0) throw std::runtime_error("starpu_task_submit failed");
    }
    starpu_task_wait_for_all();
    const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
    const cl_uint ran = readAndResetCounter();
    if (ran != tasks) throw std::runtime_error("StarPU ran " + std::to_string(ran) + " of " + std::to_string(tasks) + " tasks");
    return seconds;
}

double starpuFanOut(unsigned fanOut, unsigned depth, size_t expected) {
    Clock::time_point start = Clock::now();
    starpu_task *root = starpu_task_create();
    root->cl = &fanOutCodelet;
    auto *argument = static_cast<FanOutArgument *>(std::malloc(sizeof(FanOutArgument)));
    *argument = {depth, fanOut};
    root->cl_arg = argument;
    root->cl_arg_size = sizeof(FanOutArgument);
    root->cl_arg_free = 1;
    if (starpu_task_submit(root) != 0) throw std::runtime_error("starpu_task_submit failed");
    // Children are submitted while this waits; wait_for_all covers tasks submitted meanwhile.
    starpu_task_wait_for_all();
    const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
    const cl_uint ran = readAndResetCounter();
    if (ran != expected)
        throw std::runtime_error("StarPU fan-out ran " + std::to_string(ran) + " of " + std::to_string(expected) + " tasks");
    return seconds;
}

/// StarPU's OpenCL device number of `device`: its drivers number the devices of each platform
/// whose type they accept (GPU and accelerator; CPU with STARPU_OPENCL_ON_CPUS), platform after
/// platform.
int starpuDeviceId(const Device &device) {
    int id = 0;
    for (const Device &other : discoverDevices()) {
        if (other.index == device.index) return id;
        if (other.caps.type != DeviceType::Other) ++id;
    }
    throw std::runtime_error("StarPU: device not found");
}

}  // namespace

SuiteResult runStarpuSuite(const Device &device, const SuiteOptions &options) {
    SuiteResult result;
    result.suite = "starpu";
    // Accept CPU devices (PoCL) too, so that StarPU numbers devices as tierflow does.
    setenv("STARPU_OPENCL_ON_CPUS", "1", 0);
    setenv("STARPU_SILENT", "1", 0);
    starpu_conf conf;
    starpu_conf_init(&conf);
    conf.ncpus = 0;
    conf.ncuda = 0;
    conf.nopencl = 1;
    conf.use_explicit_workers_opencl_gpuid = 1;
    conf.workers_opencl_gpuid[0] = unsigned(starpuDeviceId(device));
    conf.sched_policy_name = "eager";
    conf.precedence_over_environment_variables = 1;
    if (starpu_init(&conf) != 0) {
        result.status = "skipped: starpu_init found no usable OpenCL worker";
        return result;
    }
    struct Shutdown {
        ~Shutdown() {
            if (state.counter) clReleaseMemObject(state.counter);
            state.counter = nullptr;
            starpu_opencl_unload_opencl(&state.program);
            starpu_shutdown();
        }
    } shutdown;
    if (starpu_opencl_worker_get_count() != 1) {
        result.status = "skipped: StarPU has no OpenCL worker";
        return result;
    }
    cl_device_id starpuDevice = nullptr;
    starpu_opencl_get_device(int(conf.workers_opencl_gpuid[0]), &starpuDevice);
    char name[256] = {};
    clGetDeviceInfo(starpuDevice, CL_DEVICE_NAME, sizeof name - 1, name, nullptr);
    if (device.caps.name != name)
        throw std::runtime_error("StarPU picked '" + std::string(name) + "', not '" + device.caps.name + "'");
    if (starpu_opencl_load_opencl_from_string(kTinyKernel, &state.program, nullptr) != 0)
        throw std::runtime_error("StarPU could not build its kernel");

    const unsigned repeats = options.quick ? 3 : 7;
    const size_t independentTasks = options.quick ? 2000 : 100000;
    const unsigned fanOut = 4, depth = options.quick ? 5 : 8;  // (4^(d+1) - 1) / 3 tasks
    size_t fanOutTasks = 0;
    for (size_t level = 1, d = 0; d <= depth; ++d, level *= fanOut) fanOutTasks += level;

    Table table{"peer_tasks",
                "Tiny tasks on " + device.caps.name + ": StarPU " + std::to_string(STARPU_MAJOR_VERSION) + "." +
                    std::to_string(STARPU_MINOR_VERSION) + " (OpenCL driver) against tierflow's dispatcher",
                {"workload", "runtime", "tasks", "seconds", "us_per_task", "tasks_per_s"},
                {},
                {"median of " + std::to_string(repeats) + " runs after a warm-up; StarPU: one task = one kernel launch "
                 "+ clFinish, submission to completion; tierflow: one package = one work-item, the generation loop "
                 "(set-up excluded)"}};
    auto add = [&](const std::string &workload, const std::string &runtime, size_t tasks, double seconds) {
        table.row({workload, runtime, int64_t(tasks), seconds, seconds / double(tasks) * 1e6, double(tasks) / seconds});
    };

    const std::string independentName = "independent";
    starpuIndependent(std::min<size_t>(independentTasks, 100));  // warm-up: kernel build, first allocations
    std::vector<double> seconds;
    for (unsigned r = 0; r < repeats; ++r) seconds.push_back(starpuIndependent(independentTasks));
    add(independentName, "starpu", independentTasks, median(seconds));
    PeerWorkloadTiming tierflowIndependent = tierflowIndependentTasks(device, independentTasks, repeats);
    add(independentName, "tierflow", independentTasks, tierflowIndependent.seconds);

    const std::string fanOutName = "fan-out " + std::to_string(fanOut) + ", depth " + std::to_string(depth);
    starpuFanOut(fanOut, 1, 1 + fanOut);
    seconds.clear();
    for (unsigned r = 0; r < repeats; ++r) seconds.push_back(starpuFanOut(fanOut, depth, fanOutTasks));
    add(fanOutName, "starpu", fanOutTasks, median(seconds));
    PeerWorkloadTiming tierflowTree = tierflowFanOut(device, fanOut, depth, repeats);
    add(fanOutName, "tierflow", fanOutTasks, tierflowTree.seconds);

    result.tables = {std::move(table)};
    return result;
}

}  // namespace tierflow::bench
