#pragma once
// tierflow's dispatcher: read this first. It includes everything a program that runs work on
// the dispatcher needs; the details are in the headers named below.
//
// Vocabulary
//   procedure     an OpenCL kernel that starts with TF_PROCEDURE_PARAMS and consumes work
//                 packages of one type; it may emit packages for any procedure of its graph
//                 (tf_reserve + tf_slot, cl/dispatcher_queue.cl). graph.h: Procedure.
//   work package  a fixed-size plain record (a multiple of 4 bytes) in a device-resident queue;
//                 the host sees it only when it uploads the initial ones.
//   graph         procedures as nodes; an edge a.precede(b) lets b start only once a and all
//                 it emitted drained. graph.h: Graph, Task.
//   event         a graph started with initial packages, a priority, an optional deadline or
//                 cancel token, and hints for tier one (cost, residency, splittable).
//                 event.h: Event, CancelToken.
//   executor      runs events over the selected devices, generation after generation (launch
//                 what has work, swap the queue arenas, read back the counters) until the graph
//                 drains. executor.h: Executor, ExecutorOptions; device.h: discoverDevices,
//                 selectDevices.
//   tier one      across devices: places events, and splits a splittable event's packages, by
//                 each device's measured rate and fixed cost per graph (load_balance.h).
//   tier two      within a device, between generations: static priorities or a priority
//                 function of the record; only the highest queued level runs, the rest waits.
//   tier three    within a launch: how a procedure's packages map to work-items, one work-item
//                 or one work-group per package, striding over the queue (graph.h:
//                 PackageMapping); queues grow on overflow and deferred packages run again.
//   binder        a procedure's function that sets its own kernel arguments (those after
//                 TF_PROCEDURE_PARAMS) once per event and device; it may allocate per-device
//                 data through the DeviceContext. graph.h: ArgumentBinder.
//   deadline, cancel  stop an event between generations (Event::deadline, Event::timeout,
//                 CancelToken); what was still queued is reported as dropped.
//   run report    what a run did: outcome, generations, packages, launches, deferrals, drops,
//                 kernel, set-up and wall time per procedure and device, where the packages
//                 ran; toJson(). run_report.h: RunReport (append and combineConcurrent merge
//                 parts run one after another or at the same time).
//
// Headers: device.h, device_context.h (buffers, kernel arguments, the program cache),
// cl_handle.h and cl_error.h (RAII OpenCL objects, ClError), graph.h, event.h, executor.h,
// run_report.h; for kernels cl/dispatcher_queue.cl, with the queue words of queue_layout.h.
// tuning_table.h (per-device tuning values) is not included: few programs need it.
// dispatcher/detail/ is the engine itself and no part of the API.
//
// Example: a countdown tree in which every package with n > 0 emits two children with n - 1
// (the full version is tests/install/example.cpp):
//
//   #include "dispatcher/dispatcher.h"
//
//   struct Countdown { cl_uint n; };
//
//   const char *source = R"CL(
//   typedef struct { uint n; } Countdown;
//   __kernel void countdown(TF_PROCEDURE_PARAMS, __global uint *visits) {
//       TF_CONTEXT(tf);
//       TF_FOR_EACH_PACKAGE(tf, i) {
//           Countdown package = *(__global const Countdown *)tf_package(&tf, i);
//           uint base;
//           if (package.n > 0 && !tf_reserve(&tf, TF_PROC_countdown, 2, &base)) {
//               tf_defer(&tf, i);  // queue full: runs again once the dispatcher has grown it
//               continue;
//           }
//           atomic_inc(visits);
//           if (package.n > 0) {
//               Countdown child = {package.n - 1};
//               *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base) = child;
//               *(__global Countdown *)tf_slot(&tf, TF_PROC_countdown, base + 1) = child;
//           }
//       }
//   }
//   )CL";
//
//   int main() {
//       tierflow::Buffer visits;
//       tierflow::Graph graph;
//       auto countdown = graph.add(tierflow::Procedure("countdown", source, "countdown", sizeof(Countdown))
//                                      .bind([&](tierflow::DeviceContext &device, tierflow::KernelArgs &args) {
//                                          cl_uint zero = 0;
//                                          visits = device.createBuffer("visits", sizeof zero,
//                                                                       CL_MEM_COPY_HOST_PTR, &zero);
//                                          args.add(visits);
//                                      }));
//       tierflow::Executor executor({tierflow::selectDevices("").front()});
//       std::vector<Countdown> roots{{10}};
//       tierflow::RunReport report = executor.run(tierflow::Event(graph, "tree").add(countdown, roots));
//       // report.packagesRun() == 2^11 - 1; report.toJson() has the statistics
//   }

#include "dispatcher/cl_error.h"
#include "dispatcher/cl_handle.h"
#include "dispatcher/device.h"
#include "dispatcher/device_context.h"
#include "dispatcher/event.h"
#include "dispatcher/executor.h"
#include "dispatcher/graph.h"
#include "dispatcher/run_report.h"
