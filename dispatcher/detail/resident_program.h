#pragma once
// Internal: the program of the resident executor for one graph. Its kernel, tf_resident, runs
// the generation loop on the device (cl/dispatcher_resident.cl) and calls each procedure's
// kernel as a function, with the procedure's own arguments: those become arguments of
// tf_resident, so the kernel is written here, from the parameter lists in the procedures'
// sources, and each procedure's binder sets its arguments at its own offset.

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <CL/cl.h>

namespace tierflow {

class Graph;

/// The parameters of `kernelName` in `source` after TF_PROCEDURE_PARAMS, as written (one string
/// each, e.g. "__global volatile uint *visits"); nullopt when the kernel's parameter list cannot
/// be found or does not start with TF_PROCEDURE_PARAMS.
std::optional<std::vector<std::string>> ownKernelParameters(std::string_view source, std::string_view kernelName);

struct ResidentProgram {
    std::string unavailable;               ///< why the graph cannot run resident; empty when it can
    std::string source;                    ///< the whole program: device API, procedures, tf_resident
    std::string options;                   ///< build options shared by all procedures
    std::vector<cl_uint> firstOwnArgument; ///< per procedure: index of its first own argument
    size_t localSize = 0;                  ///< the work-group size every procedure uses
};

/// Arguments of tf_resident before the procedures' deferred buffers and own arguments.
constexpr cl_uint kResidentPrefixArguments = 10;

/// Writes the resident program of `graph`, or says why there is none: the procedures must share
/// their build options and work-group size, name no priority function, be at most 32, and
/// declare their kernels with TF_PROCEDURE_PARAMS first. `localSize` is each procedure's
/// work-group size on the device.
ResidentProgram writeResidentProgram(const Graph &graph, const std::vector<size_t> &localSize);

}  // namespace tierflow
